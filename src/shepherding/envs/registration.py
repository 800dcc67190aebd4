"""Registers the Gymnasium id ``shepherding/Herding-v0`` (on ``import shepherding``); imports nothing else of
the package, so registering costs only Gymnasium's import."""

from __future__ import annotations

ENV_ID = "shepherding/Herding-v0"


def register_envs() -> None:
    """Register ``shepherding/Herding-v0`` (single and vector entry points) with Gymnasium, once."""
    try:
        import gymnasium
    except ImportError:  # Gymnasium is a dependency; a broken install keeps the rest of the package usable
        return
    if ENV_ID in gymnasium.registry:
        return
    gymnasium.register(
        id=ENV_ID,
        entry_point="shepherding.envs.gym:HerdingEnv",
        vector_entry_point="shepherding.envs.gym:HerdingVectorEnv",
        disable_env_checker=False,
    )
