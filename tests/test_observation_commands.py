"""The command-aware observation (`CurriculumConfig.observation_commands`): the last k
commands sent beside the three readings, built the same way by every env and the loop."""

import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from mowerlib.agent import CurriculumConfig, Policy
from mowerlib.agent.checkpoint import CheckpointError
from mowerlib.agent.network import QNetwork, observation_normalization
from mowerlib.agent.replay import ReplayBuffer, mirror_permutation
from mowerlib.baselines import PController
from mowerlib.core import (
    command_scale,
    mirror_signs,
    newest_reading,
    observation_commands_of,
    observation_size,
)
from mowerlib.evaluate import run_protocol
from mowerlib.geometry import Geometry
from mowerlib.sim import DockingConfig, MowerDockingEnv, MowerDockingVectorEnv

DOCKING = DockingConfig()
TABLE = DOCKING.action_array
V_MAX, W_MAX = command_scale(TABLE)


def test_sizes_signs_and_their_errors():
    assert observation_size(0) == 12 and observation_size(2) == 16
    assert observation_commands_of(16) == 2 and observation_commands_of(12) == 0
    with pytest.raises(ValueError, match="12 \\+ 2·k numbers.*got 13"):
        observation_commands_of(13)
    with pytest.raises(ValueError, match="integer ≥ 0, got -1"):
        observation_size(-1)
    signs = mirror_signs(1)
    assert signs[:4] == (-1.0, 1.0, -1.0, 1.0) and signs[12:] == (1.0, -1.0)  # v stays, ω flips
    obs = np.arange(16.0).reshape(1, 16)
    assert newest_reading(obs).tolist() == [[8.0, 9.0, 10.0, 11.0]]  # not the commands


def test_single_and_vector_env_agree_and_hold_the_commands_sent():
    starts = [(0.2, -0.2, 30.0), (-0.2, 0.1, -15.0), (0.05, -0.05, 25.0)]
    actions = np.random.default_rng(5).integers(0, len(TABLE), size=(60, len(starts)))
    venv = MowerDockingVectorEnv(num_envs=len(starts), curriculum_phase=2, observation_commands=2)
    singles = [MowerDockingEnv(curriculum_phase=2, observation_commands=2) for _ in starts]
    vobs, _ = venv.reset(options={"pose": starts})
    assert vobs.shape == (3, 16) and not vobs[:, 12:].any()  # at rest before the first command
    for i, (env, pose) in enumerate(zip(singles, starts, strict=True)):
        np.testing.assert_array_equal(env.reset(options={"pose": pose})[0], vobs[i])
    ended = 0
    for t in range(len(actions)):
        vobs, _, vterm, vtrunc, vinfo = venv.step(actions[t])
        for i, env in enumerate(singles):
            obs, _, term, trunc, _ = env.step(int(actions[t, i]))
            if term or trunc:
                ended += 1
                np.testing.assert_array_equal(vinfo["final_obs"][i], obs)
                v, w = TABLE[actions[t, i]]
                np.testing.assert_allclose(obs[-2:], (v / V_MAX, w / W_MAX), rtol=1e-6)
                if t:  # the command before it, one slot older
                    v0, w0 = TABLE[actions[t - 1, i]]
                    np.testing.assert_allclose(obs[12:14], (v0 / V_MAX, w0 / W_MAX), rtol=1e-6)
                obs, _ = env.reset(options={"pose": starts[i]})
                assert not obs[12:].any()  # a new episode starts at rest
            np.testing.assert_array_equal(vobs[i], obs)
    assert ended >= 2  # an autoreset was exercised


def test_gymnasium_checker_accepts_the_command_observation():
    env = MowerDockingEnv(observation_commands=1)
    check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (14,)


def test_mirror_image_negates_every_u_and_omega_but_not_v():
    buf = ReplayBuffer(10, observation_size(1), seed=0)
    obs = np.arange(1.0, 15.0, dtype=np.float32)[None]  # every number distinct and nonzero
    buf.add(obs, np.array([4]), np.array([1.0]), obs + 20, np.array([0.0]), np.array([0]))
    perm = mirror_permutation(TABLE, Geometry(DOCKING.geometry))
    sign = np.array(mirror_signs(1), dtype=np.float32)
    flipped = plain = 0
    for _ in range(40):
        batch = buf.sample(1, perm)
        if batch.action[0] == 4:
            np.testing.assert_array_equal(batch.obs[0], obs[0])
            plain += 1
        else:
            assert batch.action[0] == perm[4]
            np.testing.assert_array_equal(batch.obs[0], obs[0] * sign)
            np.testing.assert_array_equal(batch.next_obs[0], (obs[0] + 20) * sign)
            flipped += 1
    assert flipped and plain
    np.testing.assert_array_equal(buf.next_reading[0], obs[0, 8:12] + 20)  # not the commands


class CommandAwareP:
    """The P-controller on the readings, slowed to the slowest speed (same ω) after a command
    at the fastest: its actions depend on the commands its observation holds."""

    observation_commands = 1
    n_actions = len(TABLE)

    def __init__(self) -> None:
        self.p = PController(TABLE)

    def act(self, obs):
        o = np.atleast_2d(np.asarray(obs))
        a = np.atleast_1d(self.p.act(o))
        a = np.where(o[:, -2] >= 0.999, a % 7, a)  # the table is speed-major, 7 ω per speed
        return int(a[0]) if np.ndim(obs) == 1 else a


def test_the_loop_feeds_a_policy_the_commands_as_the_env_does(loop_equals_vector_env):
    policy = CommandAwareP()
    vector = loop_equals_vector_env(policy, policy.act)
    plain = run_protocol(PController(TABLE).act, "paper90", runner="vector")
    slower = sum(a.steps > b.steps for a, b in zip(vector, plain, strict=True))
    assert slower >= 60  # the commands changed what it did: it never drives fast twice in a row


def _policy(k: int, trained: int | None = None) -> Policy:
    torch.manual_seed(0)
    mean, scale = observation_normalization(Geometry(DOCKING.geometry), commands=k)
    network = QNetwork(TABLE, mean, scale)
    config = {"observation_commands": k if trained is None else trained}
    return Policy(network, DOCKING, training_config=config)


def test_a_checkpoint_carries_its_commands_and_refuses_a_mismatch(tmp_path):
    policy = _policy(1)
    loaded = Policy.load(policy.save(tmp_path / "agent.pt"))
    assert loaded.obs_size == 14 and loaded.observation_commands == 1
    obs = np.zeros(14, dtype=np.float32)
    assert loaded.act(obs) == policy.act(obs)
    with pytest.raises(ValueError, match="then 1 commands.*got shape \\(12,\\)"):
        loaded.act(np.zeros(12, dtype=np.float32))
    with pytest.raises(CheckpointError, match="observation_commands=0 but its network takes 14"):
        _policy(1, trained=0)
    with pytest.raises(CheckpointError, match="12 \\+ 2·k numbers"):
        Policy(QNetwork(TABLE, np.zeros(13), np.ones(13)), DOCKING)


def test_config_refuses_what_it_cannot_train():
    with pytest.raises(ValueError, match="integer ≥ 0"):
        CurriculumConfig(observation_commands=-1)
    with pytest.raises(ValueError, match="perturb_readings perturbs an observation of readings"):
        CurriculumConfig(observation_commands=1, perturb_readings=True)


def test_a_short_curriculum_trains_a_command_aware_agent(tmp_path):
    from mowerlib.agent import train

    config = CurriculumConfig.for_run(0, num_envs=32, phase_max_env_steps=4000,
                                      learning_starts=500)  # fmt: skip
    config = config.with_settings({"observation_commands": 2, "validation_starts": 64,
                                   "validation_every": 20})  # fmt: skip
    result = train(tmp_path / "agent.pt", config, progress=False)
    agent = Policy.load(tmp_path / "agent.pt")
    assert agent.obs_size == 16 and agent.observation_commands == 2
    assert result.curriculum.updates > 0 and result.curriculum.selected is not None
    assert agent.network.obs_mean[12:].abs().sum() == 0  # the commands are not shifted ...
    assert (agent.network.obs_scale[12:] == 1).all()  # ... nor scaled: already in [−1, 1]


def test_a_command_aware_agent_runs_in_mujoco_as_its_act_function(tmp_path):
    """The MuJoCo runner gets an agent as its bound `act` (the rule its records were made
    with); the loop must still give it the commands (it was given 12 numbers: a ValueError
    in every MuJoCo trial of the first transfer run of these agents)."""
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    pytest.importorskip("mujoco")
    from mowerlib.evaluate import run

    path = _policy(1).save(tmp_path / "agent.pt")
    summary = run("random", "mujoco", str(path), n_trials=1, seed=3, workers=1).summary
    assert summary["n_trials"] == 1 and summary["agent"] == str(path)
