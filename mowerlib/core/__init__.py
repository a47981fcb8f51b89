"""The docking task once, on numpy and the standard library only: kinematics, the readings
a step gives, how a step ends the episode, the curriculum reward's terms, the task's
configuration and the constants the rest of the code shares.

Used by the vector env, by the single env (on floats), by the reality model's plant and by
the control loop's prediction; the projection itself is `mowerlib.geometry`'s.
"""

from mowerlib.core.config import (
    PAPER_START_BOX,
    WIDE_START_BOX,
    DockingConfig,
    StartBox,
    action_grid,
)
from mowerlib.core.dynamics import DynamicsConfig, DynamicsRanges, apply_dynamics  # noqa: F401
from mowerlib.core.kinematics import (
    COMMAND_LATENCY_STEPS,
    CONTROL_PERIOD_S,
    step_unicycle,
    step_unicycle_one,
)
from mowerlib.core.ops import ARRAY, SCALAR
from mowerlib.core.reward import (
    PAPER_PHASES,
    REWARD_TERMS,
    CurriculumPhase,
    RewardConfig,
    curriculum_reward,
    reward_terms,
)
from mowerlib.core.task import (
    COMMAND_SIZE,
    FAILURES,
    HISTORY_LENGTH,
    MAX_EPISODE_STEPS,
    OBSERVATION_SIZE,
    READING_SIZE,
    SUCCESS_THETA_DEG,
    SUCCESS_X_M,
    CurriculumPhaseMixin,
    EndKind,
    command_scale,
    mirror_signs,
    newest_reading,
    normalized_commands,
    observation_commands_of,
    observation_size,
    policy_commands,
    readings_from_boxes,
    step_end,
)

__all__ = [
    "ARRAY",
    "SCALAR",
    "COMMAND_LATENCY_STEPS",
    "COMMAND_SIZE",
    "CONTROL_PERIOD_S",
    "PAPER_START_BOX",
    "StartBox",
    "WIDE_START_BOX",
    "CurriculumPhase",
    "CurriculumPhaseMixin",
    "DockingConfig",
    "EndKind",
    "FAILURES",
    "HISTORY_LENGTH",
    "MAX_EPISODE_STEPS",
    "OBSERVATION_SIZE",
    "PAPER_PHASES",
    "READING_SIZE",
    "REWARD_TERMS",
    "RewardConfig",
    "SUCCESS_THETA_DEG",
    "SUCCESS_X_M",
    "action_grid",
    "command_scale",
    "mirror_signs",
    "newest_reading",
    "normalized_commands",
    "observation_commands_of",
    "observation_size",
    "policy_commands",
    "curriculum_reward",
    "readings_from_boxes",
    "reward_terms",
    "step_end",
    "step_unicycle",
    "step_unicycle_one",
]
