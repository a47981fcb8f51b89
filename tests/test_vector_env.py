import gymnasium as gym
import numpy as np
import pytest

from mowerlib.core.reward import REWARD_TERMS
from mowerlib.sim import ENV_ID, MowerDockingEnv, MowerDockingVectorEnv


def test_make_vec_uses_the_numpy_vector_env():
    venv = gym.make_vec(ENV_ID, num_envs=8)
    assert isinstance(venv.unwrapped, MowerDockingVectorEnv)
    assert venv.unwrapped.max_episode_steps == 300
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (8, 12) and obs.dtype == np.float32


def test_single_and_vector_env_agree_step_for_step():
    starts = [(0.2, -0.2, 30.0), (-0.2, 0.1, -15.0), (0.0, 0.2, 0.0), (0.05, -0.05, 25.0)]
    rng = np.random.default_rng(3)
    actions = rng.integers(0, 21, size=(120, len(starts)))
    venv = MowerDockingVectorEnv(num_envs=len(starts), curriculum_phase=3)
    vobs, _ = venv.reset(options={"pose": starts})
    singles = [MowerDockingEnv(curriculum_phase=3) for _ in starts]
    sobs = [env.reset(options={"pose": p})[0] for env, p in zip(singles, starts, strict=True)]
    np.testing.assert_allclose(vobs, np.array(sobs), atol=1e-7)
    ended = 0
    for t in range(len(actions)):
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(actions[t])
        for i, env in enumerate(singles):
            obs, rew, term, trunc, info = env.step(int(actions[t, i]))
            assert rew == pytest.approx(vrew[i], abs=1e-9)
            assert term == vterm[i] and trunc == vtrunc[i]
            np.testing.assert_allclose(vinfo["pose"][i], info["pose"], atol=1e-12)
            for name in REWARD_TERMS:
                assert vinfo["reward_terms"][name][i] == pytest.approx(
                    info["reward_terms"][name], abs=1e-9
                )
            if term or trunc:
                ended += 1
                assert vinfo["_final_obs"][i]
                np.testing.assert_allclose(vinfo["final_obs"][i], obs, atol=1e-7)
                obs, _ = env.reset(options={"pose": starts[i]})  # same fixed start
            np.testing.assert_allclose(vobs[i], obs, atol=1e-7)
    assert ended >= 4  # autoreset was exercised


def test_vector_truncation_and_autoreset():
    venv = MowerDockingVectorEnv(num_envs=3, max_episode_steps=4)
    venv.reset(options={"pose": (0.0, -0.2, 0.0)})
    for _ in range(3):
        _, _, term, trunc, _ = venv.step(np.full(3, 3))
        assert not trunc.any()
    obs, _, term, trunc, info = venv.step(np.full(3, 3))
    assert trunc.all() and not term.any()
    assert info["_final_obs"].all() and (info["episode_steps"] == 4).all()
    first, _ = MowerDockingEnv().reset(options={"pose": (0.0, -0.2, 0.0)})
    np.testing.assert_allclose(obs, np.tile(first, (3, 1)), atol=1e-7)


def test_vector_seeded_reset_reproduces():
    a = MowerDockingVectorEnv(num_envs=16)
    b = MowerDockingVectorEnv(num_envs=16)
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=5)
    np.testing.assert_array_equal(oa, ob)
    acts = np.random.default_rng(0).integers(0, 21, size=(50, 16))
    for act in acts:
        ra = a.step(act)
        rb = b.step(act)
        np.testing.assert_array_equal(ra[0], rb[0])
        np.testing.assert_array_equal(ra[1], rb[1])


def test_vector_bad_actions_are_clear_errors():
    venv = MowerDockingVectorEnv(num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        venv.step(np.array([1, 2, 3]))
    with pytest.raises(ValueError, match="indices in 0..20, got 21"):
        venv.step(np.array([1, 21]))
    with pytest.raises(ValueError, match="integer array"):
        venv.step(np.array([0.5, 1.0]))
    with pytest.raises(ValueError, match="1 or num_envs=2 poses"):
        venv.reset(options={"pose": [(0, 0, 0)] * 3})
