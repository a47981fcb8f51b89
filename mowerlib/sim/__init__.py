"""The docking simulator: kinematics, rendering, the gymnasium env and its vector version."""

from gymnasium.envs.registration import register, registry

from mowerlib.sim.config import DockingConfig, action_grid
from mowerlib.sim.env import MAX_EPISODE_STEPS, MowerDockingEnv
from mowerlib.sim.kinematics import CONTROL_PERIOD_S, step_unicycle, step_unicycle_one
from mowerlib.sim.render import ColorMarkerReader, SimRenderer
from mowerlib.sim.reward import (
    PAPER_PHASES,
    REWARD_TERMS,
    CurriculumPhase,
    EndKind,
    RewardConfig,
    curriculum_reward,
    curriculum_reward_one,
)
from mowerlib.sim.vector_env import MowerDockingVectorEnv

ENV_ID = "mowerlib/MowerDocking-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="mowerlib.sim.env:MowerDockingEnv",
        vector_entry_point="mowerlib.sim.vector_env:MowerDockingVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )

__all__ = [
    "ENV_ID",
    "CONTROL_PERIOD_S",
    "ColorMarkerReader",
    "CurriculumPhase",
    "DockingConfig",
    "EndKind",
    "MAX_EPISODE_STEPS",
    "MowerDockingEnv",
    "MowerDockingVectorEnv",
    "PAPER_PHASES",
    "REWARD_TERMS",
    "RewardConfig",
    "SimRenderer",
    "action_grid",
    "curriculum_reward",
    "curriculum_reward_one",
    "step_unicycle",
    "step_unicycle_one",
]
