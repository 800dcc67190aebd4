"""The one colour palette of everything that draws the field: the MP4/GIF videos, the HTML replay and the
report's Fig. 7 footprints. Each colour has a name in :data:`NAMES`, so captions and legends describe what is
drawn from the same constants that draw it."""

from __future__ import annotations

BACKGROUND = "#ffffff"  # around the field
FIELD = "#f3f7ee"
FIELD_EDGE = "#888888"
GOAL = "#cfe3f7"  # the goal disc, drawn at GOAL_ALPHA over the field
GOAL_EDGE = "#5b8fc7"
GOAL_ALPHA = 0.8
OBSTACLE = "#d0d0d0"
OBSTACLE_EDGE = "#a0a0a0"
SHEEP = "#333333"
SHEEP_PATH = "#999999"  # Fig. 7: a sheep's path over the whole run
CENTRE = "#000000"  # the flock centre of mass Gamma
CIRCLE = "#555555"  # the circles round Gamma, and target markers in legends
DOG_EDGE = "#000000"  # the outline of a dog's disc
COLLECT = "#d62728"  # a collecting dog, and the sheep it chases
EXTERNAL = "#f5c400"  # a dog moved from outside (an action or a person), not by its strategy
# driving dogs, by formation member: C, CL, CR, CLL, CRR, ... (cycled beyond eight)
ROLES = ("#1f77b4", "#2ca02c", "#9467bd", "#17becf", "#8c564b", "#e377c2", "#bcbd22", "#ff7f0e")

NAMES = {
    BACKGROUND: "white",
    FIELD: "pale green",
    FIELD_EDGE: "grey",
    GOAL: "light blue",
    GOAL_EDGE: "blue",
    OBSTACLE: "light grey",
    OBSTACLE_EDGE: "grey",
    SHEEP: "dark grey",
    SHEEP_PATH: "grey",
    CENTRE: "black",
    CIRCLE: "grey",
    COLLECT: "red",
    EXTERNAL: "yellow",
    **dict(zip(ROLES, ("blue", "green", "purple", "cyan", "brown", "pink", "olive", "orange"), strict=True)),
}


def name(colour: str) -> str:
    """The colour's name in words ('red'), for captions."""
    return NAMES[colour]


def as_dict() -> dict[str, object]:
    """The palette for the HTML replay's player (JSON)."""
    return {
        "background": BACKGROUND,
        "field": FIELD,
        "fieldEdge": FIELD_EDGE,
        "goal": GOAL,
        "goalEdge": GOAL_EDGE,
        "goalAlpha": GOAL_ALPHA,
        "obstacle": OBSTACLE,
        "obstacleEdge": OBSTACLE_EDGE,
        "sheep": SHEEP,
        "centre": CENTRE,
        "dogEdge": DOG_EDGE,
        "circle": CIRCLE,
        "collect": COLLECT,
        "external": EXTERNAL,
        "roles": list(ROLES),
    }
