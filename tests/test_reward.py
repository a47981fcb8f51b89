import numpy as np
import pytest

from mowerlib.core.ops import SCALAR
from mowerlib.core.reward import (
    PAPER_PHASES,
    REWARD_TERMS,
    EndKind,
    RewardConfig,
    curriculum_reward,
    reward_terms,
)


def curriculum_reward_one(reading, end_kind, phase, target_v, config):
    """The reward of one step on floats (the single env's path)."""
    return reward_terms(reading, end_kind, phase, target_v, config, SCALAR)


TARGET_V = (0.5352, 0.0716)


def test_paper_phase_constants():
    assert [(p.c1, p.c2, p.dock_reward) for p in PAPER_PHASES] == [
        (0.05, 2.0, 0.0),
        (0.05, 5.0, 150.0),
        (0.02, 5.0, 150.0),
        (0.02, 10.0, 150.0),
    ]


def test_mid_episode_penalty_matches_hand_computation():
    reading = (0.1, -0.2, -0.05, 0.3)
    phase = RewardConfig().phase(3)  # c2 = 5
    reward, terms = curriculum_reward_one(reading, EndKind.RUNNING, phase, TARGET_V, RewardConfig())
    hand = -(10 * 0.7352 + 10 * 0.2284 + 5 * 0.1 + 5 * 0.05)
    assert reward == pytest.approx(hand, abs=1e-9)
    assert sum(terms.values()) == pytest.approx(reward, abs=1e-12)
    assert terms["dock"] == 0 and terms["failure"] == 0


def test_docked_inside_c1_earns_bonus_and_between_c1_and_2c1_earns_zero():
    cfg = RewardConfig()
    phase2 = cfg.phase(2)
    r, _ = curriculum_reward_one((0.04, 0.9, -0.049, 0.1), EndKind.DOCKED, phase2, TARGET_V, cfg)
    assert r == 150.0
    r, terms = curriculum_reward_one((0.05, 0.9, 0.0, 0.1), EndKind.DOCKED, phase2, TARGET_V, cfg)
    assert r == 0.0 and all(v == 0 for v in terms.values())
    r, _ = curriculum_reward_one((0.02, 0.9, -0.099, 0.1), EndKind.DOCKED, phase2, TARGET_V, cfg)
    assert r == 0.0
    # at 2·c1 and beyond: the ordinary penalty, even on the final step
    r, _ = curriculum_reward_one((0.1, 0.9, 0.0, 0.1), EndKind.DOCKED, phase2, TARGET_V, cfg)
    assert r == pytest.approx(-(10 * abs(0.9 - 0.5352) + 10 * abs(0.1 - 0.0716) + 5 * 0.1))


def test_phase_one_bonus_is_zero_and_failure_adds_its_penalty():
    cfg = RewardConfig()
    r, _ = curriculum_reward_one((0.0, 0.5352, 0.0, 0.0716), EndKind.DOCKED, cfg.phase(1),
                                 TARGET_V, cfg)  # fmt: skip
    assert r == 0.0
    r, terms = curriculum_reward_one((0.0, 0.5352, 0.0, 0.0716), EndKind.FAILED, cfg.phase(1),
                                     TARGET_V, cfg)  # fmt: skip
    assert terms["failure"] == -cfg.failure_penalty and r == pytest.approx(-cfg.failure_penalty)
    paper_only = RewardConfig(failure_penalty=0.0)
    r, _ = curriculum_reward_one((0.0, 0.5352, 0.0, 0.0716), EndKind.FAILED,
                                 paper_only.phase(1), TARGET_V, paper_only)  # fmt: skip
    assert r == pytest.approx(0.0, abs=1e-12)


def test_array_and_float_rewards_are_identical_on_random_readings():
    rng = np.random.default_rng(1)
    readings = rng.uniform(-0.15, 0.15, size=(2000, 4))
    ends = rng.integers(0, 3, size=2000)
    cfg = RewardConfig()
    for phase_index in (1, 2, 3, 4):
        phase = cfg.phase(phase_index)
        batch, terms = curriculum_reward(readings, ends, phase, TARGET_V, cfg)
        assert set(terms) == set(REWARD_TERMS)
        for i in range(0, 2000, 37):
            one, one_terms = curriculum_reward_one(tuple(readings[i]), int(ends[i]), phase,
                                                   TARGET_V, cfg)  # fmt: skip
            assert batch[i] == one  # the same operations in the same order
            for name in REWARD_TERMS:
                assert terms[name][i] == one_terms[name]


@pytest.mark.parametrize("bad", [0, 5, -1, 2.5, "2", True, None])
def test_unknown_phase_is_a_clear_error(bad):
    with pytest.raises(ValueError, match=r"curriculum_phase must be an integer in 1\.\.4, got"):
        RewardConfig().phase(bad)
