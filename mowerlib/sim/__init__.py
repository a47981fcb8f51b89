"""The docking simulator: kinematics, rendering, the gymnasium env and its vector version."""

from mowerlib.core import (
    CONTROL_PERIOD_S,
    MAX_EPISODE_STEPS,
    PAPER_PHASES,
    REWARD_TERMS,
    CurriculumPhase,
    DockingConfig,
    EndKind,
    RewardConfig,
    action_grid,
    curriculum_reward,
    reward_terms,
    step_unicycle,
    step_unicycle_one,
)
from mowerlib.registration import ENV_ID, register_envs
from mowerlib.sim.env import MowerDockingEnv
from mowerlib.sim.render import ColorMarkerReader, SimRenderer
from mowerlib.sim.rollout import Rollout, rollout
from mowerlib.sim.vector_env import MowerDockingVectorEnv

register_envs()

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
    "Rollout",
    "RewardConfig",
    "SimRenderer",
    "action_grid",
    "curriculum_reward",
    "reward_terms",
    "rollout",
    "step_unicycle",
    "step_unicycle_one",
]
