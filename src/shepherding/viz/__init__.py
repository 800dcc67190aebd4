"""Watching runs: MP4/GIF animations and a self-contained HTML replay of a recorded trajectory.

Both draw from :func:`shepherding.viz.frames.frames`, so they show the same flock centre, circles and dog roles.
"""

from shepherding.viz.frames import Frames, frames
from shepherding.viz.replay import replay_html, write_replay
from shepherding.viz.video import write_video

__all__ = ["Frames", "frames", "replay_html", "write_replay", "write_video"]
