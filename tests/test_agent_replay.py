"""Replay buffer: storage, seeded sampling, bootstrapping flags and reward relabelling."""

import numpy as np
import pytest

from mowerlib.agent.curriculum import store_transitions
from mowerlib.agent.perturb import PerturbationConfig, ReadingPerturbation
from mowerlib.agent.replay import ReplayBuffer
from mowerlib.geometry import Geometry
from mowerlib.sim import DockingConfig, EndKind, MowerDockingVectorEnv

STRAIGHT_FAST = 17  # (0.2 m/s, 0 rad/s) in the default table
STRAIGHT_SLOW = 3  # (0.05 m/s, 0 rad/s)


def test_default_action_indices_used_here():
    table = DockingConfig().actions
    assert table[STRAIGHT_FAST] == (0.2, 0.0) and table[STRAIGHT_SLOW] == (0.05, 0.0)


def _rows(n, start=0):
    k = np.arange(start, start + n, dtype=np.float32)
    return (
        np.repeat(k[:, None], 12, axis=1),
        (np.arange(start, start + n) % 21),
        k * 10,
        np.repeat(-k[:, None], 12, axis=1),
        (k % 2 == 0).astype(np.float32),
        np.full(n, EndKind.RUNNING),
    )


def test_ring_buffer_keeps_the_newest_transitions():
    buf = ReplayBuffer(5, seed=0)
    buf.add(*_rows(3))
    assert len(buf) == 3
    buf.add(*_rows(4, start=3))  # 7 written into 5 slots: 0 and 1 overwritten
    assert len(buf) == 5
    assert sorted(buf.obs[:, 0].tolist()) == [2, 3, 4, 5, 6]
    for i in range(5):
        k = buf.obs[i, 0]
        assert buf.reward[i] == 10 * k and buf.next_obs[i, 5] == -k
        assert buf.action[i] == int(k) % 21 and buf.terminated[i] == float(k % 2 == 0)


def test_sampling_is_seeded_and_returns_consistent_rows():
    a, b = ReplayBuffer(100, seed=7), ReplayBuffer(100, seed=7)
    for buf in (a, b):
        buf.add(*_rows(50))
    sa, sb = a.sample(32), b.sample(32)
    np.testing.assert_array_equal(sa.obs, sb.obs)
    assert sa.action.dtype == np.int64 and sa.obs.shape == (32, 12)
    k = sa.obs[:, 0]
    np.testing.assert_array_equal(sa.reward, 10 * k)
    np.testing.assert_array_equal(sa.next_obs[:, 3], -k)
    np.testing.assert_array_equal(sa.action, k.astype(int) % 21)
    c = ReplayBuffer(100, seed=8)
    c.add(*_rows(50))
    assert not np.array_equal(c.sample(32).obs, sa.obs)


def test_empty_buffer_and_bad_capacity_errors():
    with pytest.raises(ValueError, match="empty"):
        ReplayBuffer(10).sample(4)
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(0)


def test_truncation_bootstraps_and_termination_does_not():
    """A time-limit end is stored with terminated = 0 and s' = the final observation; a dock
    is stored with terminated = 1."""
    venv = MowerDockingVectorEnv(num_envs=2, max_episode_steps=3)
    obs, _ = venv.reset(options={"pose": [(0.0, -0.2, 0.0), (0.0, 0.99, 0.0)]})
    buf = ReplayBuffer(100, seed=0)
    actions = np.array([STRAIGHT_SLOW, STRAIGHT_FAST])
    for t in range(3):
        next_obs, reward, term, trunc, info = venv.step(actions)
        store_transitions(buf, obs, actions, next_obs, reward, term, trunc, info)
        if t == 0:  # env 1 docks at once
            assert term[1] and info["end_kind"][1] == EndKind.DOCKED
            assert buf.terminated[1] == 1.0 and buf.end_kind[1] == EndKind.DOCKED
            np.testing.assert_allclose(buf.next_obs[1], info["final_obs"][1])
        if t == 2:  # env 0 hits the time limit
            assert trunc[0] and not term[0]
            row = 2 * t  # rows are written env-major per step
            assert buf.terminated[row] == 0.0 and buf.end_kind[row] == EndKind.RUNNING
            np.testing.assert_allclose(buf.next_obs[row], info["final_obs"][0])
            assert not np.allclose(next_obs[0], info["final_obs"][0])  # autoreset happened
        obs = next_obs
    assert buf.terminated[[0, 2, 4]].sum() == 0.0


def _collect(phase, steps=40, seed=0):
    """Random actions from near-target starts (so many episodes dock), stored in a buffer;
    returns the buffer and the env's own rewards."""
    rng = np.random.default_rng(seed)
    poses = [(x, y, th) for x in (-0.03, 0.0, 0.02) for y in (0.85, 0.93) for th in (-4.0, 3.0)]
    venv = MowerDockingVectorEnv(num_envs=len(poses), curriculum_phase=phase)
    obs, _ = venv.reset(seed=seed, options={"pose": poses})
    buf = ReplayBuffer(10_000, seed=0)
    rewards = []
    for _ in range(steps):
        actions = rng.integers(0, 21, size=len(poses))
        next_obs, reward, term, trunc, info = venv.step(actions)
        store_transitions(buf, obs, actions, next_obs, reward, term, trunc, info)
        rewards.append(reward)
        obs = next_obs
    return buf, np.concatenate(rewards)


@pytest.mark.parametrize("old, new", [(1, 3), (2, 4), (4, 1)])
def test_relabelling_yields_the_new_phases_rewards(old, new):
    buf, old_rewards = _collect(old)
    _, new_rewards = _collect(new)  # same starts and actions, the env's own phase-`new` reward
    np.testing.assert_allclose(buf.reward[: len(buf)], old_rewards, rtol=1e-6, atol=1e-4)
    assert not np.allclose(old_rewards, new_rewards)  # the phases really differ here
    config = DockingConfig()
    tr = Geometry(config.geometry).target_readings
    buf.relabel(config.reward.phase(new), (tr[1], tr[3]), config.reward)
    np.testing.assert_allclose(buf.reward[: len(buf)], new_rewards, rtol=1e-6, atol=1e-4)
    assert (buf.end_kind == EndKind.DOCKED).sum() > 10


def test_perturbed_readings_add_noise_and_hold_dropped_markers():
    cfg = PerturbationConfig(noise_std=0.01, drop_probability=0.3)
    p = ReadingPerturbation(cfg, num_envs=2000, seed=0)
    base = np.tile(np.array([0.1, 0.5, -0.1, 0.1], np.float32), (2000, 3))
    first = p.reset(base)
    np.testing.assert_array_equal(first[:, :4], first[:, 8:])  # history filled with one reading
    assert 0.008 < np.std(first[:, 8] - 0.1) < 0.012
    moved = base + 0.2
    out = p.step(moved)
    held = np.isclose(out[:, 8], first[:, 8])  # the stop button's reading was held
    assert 0.25 < held.mean() < 0.35
    np.testing.assert_array_equal(out[held, 9], first[held, 9])  # u and v held together
    assert np.abs(out[~held, 8] - 0.3).max() < 0.06
    np.testing.assert_array_equal(out[:, 4:8], first[:, 8:])  # history shifted
