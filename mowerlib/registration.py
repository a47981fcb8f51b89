"""Registers the gymnasium env ids (string entry points: nothing heavy is imported until
`gym.make`)."""

from __future__ import annotations

from mowerlib.core.task import MAX_EPISODE_STEPS

__all__ = ["ENV_ID", "register_envs"]

ENV_ID = "mowerlib/MowerDocking-v0"


def register_envs() -> None:
    """Register `mowerlib/MowerDocking-v0` (single env and numpy vector env) once."""
    from gymnasium.envs.registration import register, registry

    if ENV_ID not in registry:
        register(
            id=ENV_ID,
            entry_point="mowerlib.sim.env:MowerDockingEnv",
            vector_entry_point="mowerlib.sim.vector_env:MowerDockingVectorEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
        )
