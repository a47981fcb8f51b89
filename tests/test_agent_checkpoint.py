"""Checkpoints and the Policy: round trip, acting, clear errors, ONNX export."""

import numpy as np
import pytest
import torch

from mowerlib.agent.checkpoint import CheckpointError, Policy, _plain, docking_config_from_dict
from mowerlib.agent.network import QNetwork, observation_normalization
from mowerlib.geometry import Geometry, GeometryConfig
from mowerlib.sim import DockingConfig, MowerDockingEnv, MowerDockingVectorEnv, action_grid

torch.set_num_threads(1)


def _policy(config: DockingConfig | None = None, seed: int = 0) -> Policy:
    config = config or DockingConfig()
    mean, scale = observation_normalization(Geometry(config.geometry))
    torch.manual_seed(seed)
    net = QNetwork(config.action_array, mean, scale)
    return Policy(net, config, training_config={"note": "test", "gamma": 0.99})


@pytest.fixture
def saved(tmp_path):
    policy = _policy()
    path = policy.save(tmp_path / "agent.pt")
    return policy, path


def test_round_trip_keeps_weights_configs_and_actions(saved):
    policy, path = saved
    loaded = Policy.load(path)
    obs = np.random.default_rng(0).uniform(-0.7, 0.7, size=(200, 12)).astype(np.float32)
    np.testing.assert_array_equal(loaded.act(obs), policy.act(obs))
    np.testing.assert_allclose(loaded.q_values(obs), policy.q_values(obs))
    assert loaded.docking_config == policy.docking_config
    assert loaded.training_config == {"note": "test", "gamma": 0.99}
    for k, v in policy.network.state_dict().items():
        torch.testing.assert_close(loaded.network.state_dict()[k], v)


def test_docking_config_survives_the_plain_dict_round_trip():
    config = DockingConfig(
        actions=action_grid((0.1, 0.2), (-0.2, 0.0, 0.2)),
        geometry=GeometryConfig(camera_y_m=2.6),
        start_theta_deg=(-20.0, 20.0),
    )
    assert docking_config_from_dict(_plain(config)) == config


def test_act_and_command_for_one_observation_and_a_batch(saved):
    policy, _ = saved
    env = MowerDockingEnv()
    obs, _ = env.reset(seed=0)
    a = policy.act(obs)
    assert isinstance(a, int) and 0 <= a < 21
    assert policy.act(obs[None])[0] == a
    v, w = policy.command(obs)
    assert (v, w) == DockingConfig().actions[a]
    batch = np.stack([obs, obs * 0.5])
    cmds = policy.command(batch)
    assert cmds.shape == (2, 2)
    np.testing.assert_array_equal(cmds, DockingConfig().action_array[policy.act(batch)])
    q = policy.q_values(obs)
    assert q.shape == (21,) and a == int(np.argmax(q))


def test_bad_observations_give_clear_errors(saved):
    policy, _ = saved
    with pytest.raises(ValueError, match=r"12 numbers.*got shape \(8,\)"):
        policy.act(np.zeros(8))
    with pytest.raises(ValueError, match="NaN"):
        policy.act(np.full(12, np.nan))


def test_mismatched_action_table_names_both_tables(saved):
    _, path = saved
    other = DockingConfig(actions=action_grid((0.1,), (-0.3, 0.0, 0.3)))
    with pytest.raises(CheckpointError, match=r"21 actions.*but the env has 3 actions") as err:
        Policy.load(path, docking_config=other)
    assert "(0.1, -0.3)" in str(err.value) and "(0.05, -0.6)" in str(err.value)
    policy = Policy.load(path)
    with pytest.raises(CheckpointError, match="3 actions"):
        policy.check_env(MowerDockingVectorEnv(2, config=other))
    policy.check_env(MowerDockingVectorEnv(2))  # the matching env passes
    policy.check_env(MowerDockingEnv())


def test_mismatched_observation_size_names_both_sizes(saved):
    _, path = saved
    with pytest.raises(CheckpointError, match=r"takes 12 numbers but the env gives 8"):
        Policy.load(path, obs_size=8)


def test_corrupt_and_foreign_files_give_clear_errors(tmp_path, saved):
    _, path = saved
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(path.read_bytes()[:300])  # truncated
    with pytest.raises(CheckpointError, match="corrupt.pt is not a readable"):
        Policy.load(bad)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="not a readable"):
        Policy.load(junk)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(CheckpointError, match="format None"):
        Policy.load(foreign)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        Policy.load(tmp_path / "missing.pt")


def test_tampered_weights_are_reported(tmp_path, saved):
    _, path = saved
    data = torch.load(path, weights_only=True)
    data["state_dict"]["final.weight"] = torch.zeros(1, 7)
    torch.save(data, tmp_path / "tampered.pt")
    with pytest.raises(CheckpointError, match="weights do not fit"):
        Policy.load(tmp_path / "tampered.pt")


def test_save_is_atomic_and_leaves_no_temporary_file(saved):
    policy, path = saved
    policy.save(path)  # overwrite in place
    leftovers = [p.name for p in path.parent.iterdir() if p.name != "agent.pt"]
    assert leftovers == []


def test_onnx_runtime_picks_the_same_actions_on_1000_random_observations(tmp_path, saved):
    ort = pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    policy, _ = saved
    onnx_path = policy.export_onnx(tmp_path / "agent.onnx")
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(0)
    obs = rng.uniform(-0.8, 0.8, size=(1000, 12)).astype(np.float32)
    (q_onnx,) = session.run(["q_values"], {"obs": obs})
    assert q_onnx.shape == (1000, 21)
    np.testing.assert_array_equal(q_onnx.argmax(axis=1), policy.act(obs))
    np.testing.assert_allclose(q_onnx, policy.q_values(obs), rtol=1e-5, atol=1e-5)


def test_training_config_with_defaults_round_trips(tmp_path):
    from mowerlib.agent import CurriculumConfig

    policy = _policy()
    policy.training_config = CurriculumConfig()
    policy.save(tmp_path / "a.pt")
    loaded = Policy.load(tmp_path / "a.pt")
    cfg = loaded.training_config
    assert cfg["phase_thresholds"] == [-260.0, -130.0, -150.0, None]
    assert cfg["dqn"]["gamma"] == 0.99 and cfg["perturbation"]["noise_px"] == 0.4
    assert cfg["start_theta_deg"] == [-40.0, 40.0]


def test_two_trainings_with_one_seed_give_the_same_checkpoint_bytes(tmp_path):
    """A short budget, twice, one seed: the same agent file byte for byte (no wall clock in
    the checkpoint, no temporary file name inside the archive), and the same episode log."""
    import hashlib
    import subprocess
    import sys

    digests = []
    for run in ("a", "b"):
        out = tmp_path / run / "agent.pt"
        done = subprocess.run([sys.executable, "-m", "mowerlib.cli", "train", "--out", str(out),
                               "--seed", "3", "--phase-env-steps", "4096", "--num-envs", "64",
                               "--quiet"], capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-2000:]
        digests.append([hashlib.sha256(p.read_bytes()).hexdigest()
                        for p in (out, out.with_name("agent.pt.episodes.csv"))])  # fmt: skip
    assert digests[0] == digests[1]
