"""Replay buffer: storage, seeded sampling, bootstrapping flags and reward relabelling."""

import numpy as np
import pytest

from mowerlib.agent.curriculum import store_transitions
from mowerlib.agent.perturb import PerturbationConfig, ReadingPerturbation
from mowerlib.agent.replay import ReplayBuffer, mirror_permutation
from mowerlib.geometry import Geometry, GeometryConfig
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


def test_perturbed_transitions_store_noisy_obs_but_the_true_next_reading():
    venv = MowerDockingVectorEnv(num_envs=8, max_episode_steps=5)
    obs, _ = venv.reset(seed=0)
    perturb = ReadingPerturbation(PerturbationConfig(noise_px=3.2), 8, seed=0)  # 0.02 in u
    agent_obs = perturb.reset(obs)
    buf = ReplayBuffer(100, seed=0)
    for _ in range(5):
        actions = np.full(8, STRAIGHT_FAST)
        next_obs, reward, term, trunc, info = venv.step(actions)
        seen = store_transitions(
            buf, agent_obs, actions, next_obs, reward, term, trunc, info, perturb
        )
        true_next = np.where((term | trunc)[:, None], info.get("final_obs", next_obs), next_obs)
        agent_obs = perturb.reset(next_obs, term | trunc) if (term | trunc).any() else seen
    n = len(buf)
    assert n == 40
    np.testing.assert_allclose(buf.next_reading[32:40], true_next[:, -4:], atol=1e-6)
    noise = buf.next_obs[:n, -4:] - buf.next_reading[:n]
    assert 0.015 < noise[:, 0].std() < 0.025  # the agent saw noisy readings: 3.2 px in u ...
    assert 0.028 < noise[:, 1].std() < 0.043  # ... and in v (2/180 per px rather than 2/320)
    np.testing.assert_allclose(buf.reward[32:40], reward, rtol=1e-6)  # the env's reward


def test_perturbed_readings_add_noise_and_hold_dropped_markers():
    cfg = PerturbationConfig(noise_px=1.6, drop_probability=0.3)  # σ 0.01 in u, 0.0178 in v
    p = ReadingPerturbation(cfg, num_envs=2000, seed=0)
    base = np.tile(np.array([0.1, 0.5, -0.1, 0.1], np.float32), (2000, 3))
    first = p.reset(base)
    np.testing.assert_array_equal(first[:, :4], first[:, 8:])  # history filled with one reading
    assert 0.008 < np.std(first[:, 8] - 0.1) < 0.012  # u: 1.6 px · 2/320
    assert 0.015 < np.std(first[:, 9] - 0.5) < 0.021  # v: 1.6 px · 2/180
    moved = base + 0.2
    out = p.step(moved)
    held = np.isclose(out[:, 8], first[:, 8])  # the stop button's reading was held
    assert 0.25 < held.mean() < 0.35
    np.testing.assert_array_equal(out[held, 9], first[held, 9])  # u and v held together
    assert np.abs(out[~held, 8] - 0.3).max() < 0.06
    np.testing.assert_array_equal(out[:, 4:8], first[:, 8:])  # history shifted


def test_mirror_permutation_maps_each_action_to_v_minus_omega():
    table = DockingConfig().action_array
    perm = mirror_permutation(table, Geometry())
    np.testing.assert_allclose(table[perm], table * [1.0, -1.0])
    np.testing.assert_array_equal(perm[perm], np.arange(len(table)))
    with pytest.raises(ValueError, match="no mirror image"):
        mirror_permutation(np.array([[0.1, 0.0], [0.1, 0.3]]))
    yawed = Geometry(GeometryConfig(camera_yaw_deg=3.0))
    with pytest.raises(ValueError, match="not left–right symmetric"):
        mirror_permutation(table, yawed)


def test_mirrored_samples_are_real_transitions_of_the_mirrored_env():
    """A mirrored transition equals what the env does from the mirrored pose with the
    mirrored action, and keeps the reward."""
    rng = np.random.default_rng(4)
    n = 64
    poses = np.column_stack(
        [rng.uniform(-0.2, 0.2, n), rng.uniform(-0.2, 0.8, n), rng.uniform(-30, 30, n)]
    )
    actions = rng.integers(0, 21, n)
    perm = mirror_permutation(DockingConfig().action_array)

    def one_step(p, a):
        venv = MowerDockingVectorEnv(num_envs=n, curriculum_phase=4)
        obs, _ = venv.reset(options={"pose": p})
        next_obs, reward, term, trunc, info = venv.step(a)
        return obs, next_obs, reward

    obs, next_obs, reward = one_step(poses, actions)
    m_obs, m_next, m_reward = one_step(poses * [-1, 1, -1], perm[actions])
    buf = ReplayBuffer(n, seed=0)
    buf.add(obs, actions, reward, next_obs, np.zeros(n), np.zeros(n, dtype=int))
    batch = buf.sample(4000, mirror=perm)
    # v readings are unchanged by the mirror: they identify each sampled row's transition
    key = obs[:, 1] + 10 * obs[:, 3]
    i = np.argmin(np.abs((batch.obs[:, 1] + 10 * batch.obs[:, 3])[:, None] - key[None]), axis=1)
    flipped = batch.action != actions[i]  # no action in this draw is its own mirror ...
    keep = perm[actions] != actions  # ... unless ω = 0: leave those rows out
    flipped, rows = flipped[keep[i]], np.flatnonzero(keep[i])
    assert 0.45 < flipped.mean() < 0.55
    for row, f in zip(rows, flipped, strict=True):
        src_obs, src_next = (m_obs, m_next) if f else (obs, next_obs)
        np.testing.assert_allclose(batch.obs[row], src_obs[i[row]], atol=1e-6)
        np.testing.assert_allclose(batch.next_obs[row], src_next[i[row]], atol=1e-6)
        expected_action = perm[actions[i[row]]] if f else actions[i[row]]
        assert batch.action[row] == expected_action
        assert batch.reward[row] == pytest.approx(m_reward[i[row]], abs=1e-4)
        assert m_reward[i[row]] == pytest.approx(reward[i[row]], abs=1e-4)
