"""The curriculum trainer: phase ends, relabelling, logs, Fig. 4, `train` and its checkpoint."""

import dataclasses

import numpy as np
import pytest
import torch

from mowerlib.agent import (
    CurriculumConfig,
    DQNConfig,
    PerturbationConfig,
    Policy,
    plot_training_curves,
    read_episode_log,
    train,
    train_curriculum,
)
from mowerlib.agent.curriculum import EPISODE_LOG_COLUMNS, MovingAverage
from mowerlib.core import DockingConfig
from mowerlib.sim import EndKind

torch.set_num_threads(1)

TINY_DQN = DQNConfig(
    batch_size=32, buffer_size=5_000, learning_starts=200, epsilon_decay_steps=2_000, seed=1
)


def tiny(**overrides) -> CurriculumConfig:
    base = dict(
        num_envs=16,
        phase_thresholds=(1e9,) * 4,
        phase_max_env_steps=(1_600,) * 4,
        return_window=10,
        validation_starts=16,
        validation_every=20,
        dqn=TINY_DQN,
    )
    base.update(overrides)
    return CurriculumConfig(**base)


def test_moving_average_over_a_window():
    avg = MovingAverage(3)
    avg.add(np.array([1.0, 2.0]))
    assert not avg.full and avg.mean == pytest.approx(1.5)
    avg.add(np.array([3.0, 10.0]))  # window now (2, 3, 10)
    assert avg.full and avg.mean == pytest.approx(5.0)
    for v in range(100):
        avg.add(np.array([float(v)]))
    assert avg.mean == pytest.approx(98.0)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("agent")
    result = train(out / "agent.pt", tiny(), progress=False)
    return out, result


def test_smoke_training_runs_every_phase_to_its_budget_and_says_so(trained):
    _, result = trained
    phases = result.curriculum.phases
    assert [p.phase for p in phases] == [1, 2, 3, 4]
    for p in phases:
        assert p.env_steps == 1_600 and not p.reached_threshold
        assert "step budget of 1,600 env steps exhausted" in p.message and "BELOW" in p.message
    assert result.curriculum.env_steps == 6_400
    # updates start after learning_starts transitions, one per vector step
    assert result.curriculum.updates == (6_400 - 200) // 16 + 1
    assert result.curriculum.selected is not None and result.curriculum.selected["phase"] == 4


def test_episode_log_has_every_column_and_consistent_rows(trained):
    out, result = trained
    log = read_episode_log(result.episode_log)
    assert result.episode_log == out / "agent.pt.episodes.csv"
    assert set(log) == set(EPISODE_LOG_COLUMNS)
    n = len(log["phase"])
    assert n > 40 and set(np.unique(log["phase"]).astype(int)) == {1, 2, 3, 4}
    assert np.all(np.diff(log["global_step"]) >= 0) and np.all(np.diff(log["phase"]) >= 0)
    np.testing.assert_allclose(log["episode_return"], result.curriculum.episodes["episode_return"],
                               atol=1e-3)  # fmt: skip
    docked = log["end_kind"] == EndKind.DOCKED
    assert np.all(log["y_error_cm"][docked] >= 0)  # a dock is Y ≥ 1 m
    ok = docked & (np.abs(log["x_error_cm"]) < 4) & (np.abs(log["theta_error_deg"]) < 7)
    np.testing.assert_array_equal(log["success"].astype(bool), ok)
    assert np.all(log["episode_length"] >= 1)


def test_checkpoint_loads_and_acts_like_the_trained_network(trained):
    out, result = trained
    policy = Policy.load(out / "agent.pt")
    obs = np.random.default_rng(0).uniform(-0.6, 0.6, size=(300, 12)).astype(np.float32)
    agent = result.curriculum.agent
    np.testing.assert_array_equal(policy.act(obs), agent.act(obs, 0.0, {}))
    assert policy.training_config["num_envs"] == 16
    assert policy.training_config["dqn"]["batch_size"] == 32
    assert policy.training_summary["env_steps"] == 6_400
    assert policy.docking_config == result.curriculum.docking_config


def test_figure_4_has_four_panels(trained, tmp_path):
    out, result = trained
    png = out / "agent.pt.training.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image as mpimg

    assert mpimg.imread(png).shape[:2] == (840, 1200)
    again = plot_training_curves(result.episode_log, tmp_path / "fig4.png", window=5)
    assert len(again.axes) == 4
    assert (tmp_path / "fig4.png").stat().st_size > 10_000


def test_a_reached_threshold_ends_the_phase_early_and_is_logged(tmp_path):
    cfg = tiny(phase_thresholds=(-1e9, 1e9), phase_max_env_steps=(8_000, 800), return_window=5)
    result = train_curriculum(cfg, progress=False)
    first, second = result.phases
    assert first.reached_threshold and first.env_steps < 8_000
    assert "reached the threshold" in first.message
    assert not second.reached_threshold and second.env_steps == 800


def test_training_is_reproducible_for_a_seed():
    cfg = tiny(phase_thresholds=(1e9,), phase_max_env_steps=(1_200,), select_best_policy=False)
    a = train_curriculum(cfg, progress=False)
    b = train_curriculum(cfg, progress=False)
    np.testing.assert_array_equal(a.episodes["episode_return"], b.episodes["episode_return"])
    for p, q in zip(a.agent.online.parameters(), b.agent.online.parameters(), strict=True):
        torch.testing.assert_close(p, q)


def test_perturbed_readings_change_what_the_agent_sees_not_the_env():
    dqn = dataclasses.replace(TINY_DQN, learning_starts=800)
    base = dict(
        phase_thresholds=(1e9,), phase_max_env_steps=(1_600,), select_best_policy=False, dqn=dqn
    )
    noisy_cfg = tiny(
        **base,
        perturb_readings=True,
        perturbation=PerturbationConfig(noise_px=1.6, drop_probability=0.2),
    )
    noisy = train_curriculum(noisy_cfg, progress=False)
    clean = train_curriculum(tiny(**base), progress=False)
    assert noisy.env_steps == clean.env_steps == 1_600
    # the first 800 steps act at random with the same seed: same episodes, same env rewards
    first = clean.episodes["global_step"] <= 800
    k = int(first.sum())
    assert k > 0
    np.testing.assert_allclose(noisy.episodes["episode_return"][:k],
                               clean.episodes["episode_return"][:k])  # fmt: skip
    # afterwards the greedy choices see different inputs, so the runs part
    assert not np.array_equal(noisy.episodes["episode_return"], clean.episodes["episode_return"])


def test_config_errors():
    with pytest.raises(ValueError, match="one value per phase"):
        CurriculumConfig(phase_thresholds=(0.0,) * 3)


def test_phase_changes_relabel_the_kept_buffer(monkeypatch):
    from mowerlib.agent.replay import ReplayBuffer
    from mowerlib.sim import PAPER_PHASES, curriculum_reward

    calls = []
    original = ReplayBuffer.relabel

    def recording(self, phase, target_v, reward_config):
        before = len(self)
        original(self, phase, target_v, reward_config)
        expected, _ = curriculum_reward(
            self.next_reading[:before], self.end_kind[:before], phase, target_v, reward_config
        )
        np.testing.assert_allclose(self.reward[:before], expected, rtol=1e-6, atol=1e-4)
        calls.append((phase, before))

    monkeypatch.setattr(ReplayBuffer, "relabel", recording)
    train_curriculum(tiny(phase_max_env_steps=(800,) * 4), progress=False)
    assert [c[0] for c in calls] == list(PAPER_PHASES[1:])
    assert [c[1] for c in calls] == [800, 1600, 2400]  # the buffer is kept, not emptied


def test_greedy_validation_figures_match_single_env_rollouts():
    import math

    from mowerlib.agent.curriculum import GreedyValidation
    from mowerlib.sim import DockingConfig, MowerDockingEnv

    class Straight:  # always (0.2 m/s, 0 rad/s)
        def act(self, obs, epsilon, workspace=None):
            return np.full(len(obs), 17)

    task = DockingConfig()
    wide = dataclasses.replace(task, start_x_m=(-0.3, 0.3), start_theta_deg=(-40.0, 40.0))
    validation = GreedyValidation(wide, 60, seed=0, max_episode_steps=300, task=task)
    figures = validation.run(Straight(), phase=4)
    inside = validation.in_task
    assert np.all(np.abs(validation.poses[:, 0]) <= 0.3)  # drawn from the training box
    np.testing.assert_array_equal(
        inside, (np.abs(validation.poses[:, 0]) <= 0.2) & (np.abs(validation.poses[:, 2]) <= 30)
    )
    assert 10 < inside.sum() < 50
    env = MowerDockingEnv(curriculum_phase=4)
    x_cm, th, ret, ok = [], [], [], []
    for pose in validation.poses:
        env.reset(options={"pose": tuple(pose)})
        total, done = 0.0, False
        while not done:
            _, r, done, trunc, info = env.step(17)
            total += r
            done = done or trunc
        x, _, theta = info["pose"]
        x_cm.append(100 * abs(x))
        th.append(abs(math.degrees(theta)))
        ret.append(total)
        ok.append(info["end_kind"] == EndKind.DOCKED and x_cm[-1] < 4 and th[-1] < 7)
    x_cm, th, ok = np.array(x_cm), np.array(th), np.array(ok)
    assert figures["return"] == pytest.approx(np.mean(ret), rel=1e-9)  # every start
    assert figures["success_rate"] == pytest.approx(ok.mean())
    assert figures["mae_x_cm"] == pytest.approx(x_cm[inside].mean(), rel=1e-9)  # task's box
    assert figures["mae_theta_deg"] == pytest.approx(th[inside].mean(), rel=1e-9)
    precise = ok & (x_cm < 2) & (th < 3)
    assert figures["precise_rate"] == pytest.approx(precise[inside].mean())
    assert figures["precise_rate_all"] == pytest.approx(precise.mean())
    offsets = 0.5 * (x_cm[inside].mean() / 0.5 + th[inside].mean())
    assert figures["offsets"] == pytest.approx(offsets)
    assert 0 < ok.mean() < 1  # the straight policy docks some starts, not all


def test_select_snapshot_uses_tolerances_then_offsets():
    from mowerlib.agent.validation import select_snapshot

    def f(success, precise, offsets):
        return {"success_rate": success, "precise_rate_all": precise, "offsets": offsets}

    figures = [
        f(1.000, 0.95, 0.40),  # docks everything but is less often precise
        f(0.997, 1.00, 0.90),  # within the docking tolerance, always precise, coarser
        f(0.996, 0.995, 0.50),  # within both tolerances and the smallest offsets: chosen
        f(0.990, 1.00, 0.10),  # docks too few starts, however precise
    ]
    assert select_snapshot(figures) == 2
    assert select_snapshot(figures[:1]) == 0
    with pytest.raises(ValueError, match="no snapshots"):
        select_snapshot([])


def test_trainer_named_steps_collect_update_validate_change_phase():
    from mowerlib.agent.trainer import CurriculumTrainer

    trainer = CurriculumTrainer(tiny(), DockingConfig(), progress=False)
    trainer.obs, _ = trainer.venv.reset(seed=0)
    phase = trainer.change_phase(1)
    assert phase.budget == 1_600 and phase.threshold == 1e9
    for _ in range(13):  # 13 × 16 = 208 transitions: learning starts after 200
        trainer.collect(phase)
    assert trainer.env_steps == phase.steps == 208 and len(trainer.buffer) == 208
    assert trainer.learning and trainer.agent.n_updates == 0
    trainer.update(phase)
    assert trainer.agent.n_updates == TINY_DQN.updates_per_step
    trainer.validate(phase)
    assert trainer.snapshots == []  # snapshots are taken in the final phase only
    final = trainer.change_phase(4)
    assert trainer.venv.curriculum_phase == 4 and final.steps == 0
    final.steps = 20 * 16  # a validation step of the final phase
    trainer.validate(final)
    figures, state = trainer.snapshots[0]
    assert figures["phase"] == 4 and figures["env_steps"] == trainer.env_steps
    assert set(state) == set(trainer.agent.online.state_dict())
    trainer.update(final)  # the final phase's learning rate: 1/5 of the way down
    lr = trainer.agent.optimizer.lr
    assert lr == pytest.approx(TINY_DQN.learning_rate + 0.2 * (
        TINY_DQN.final_learning_rate - TINY_DQN.learning_rate))  # fmt: skip


def test_config_for_run_applies_a_runs_overrides():
    cfg = CurriculumConfig.for_run(3, num_envs=8, phase_max_env_steps=1000, learning_starts=50)
    assert cfg.seed == cfg.dqn.seed == 3 and cfg.num_envs == 8
    assert cfg.phase_max_env_steps == (1000,) * 4 and cfg.dqn.learning_starts == 50
    default = CurriculumConfig.for_run()
    assert default == dataclasses.replace(CurriculumConfig(), dqn=dataclasses.replace(
        CurriculumConfig().dqn, seed=0))  # fmt: skip


def test_patience_stop_counts_validations_since_the_kept_snapshot_last_changed():
    from mowerlib.agent.validation import patience_stop

    def f(offsets, success=1.0):
        return {"success_rate": success, "precise_rate_all": 1.0, "offsets": offsets}

    # kept: #0, #1, #1, #1, #4 (better offsets), then #4 for three more validations
    figures = [f(0.9), f(0.5), f(0.7), f(0.6), f(0.3), f(0.8), f(0.4), f(0.35)]
    assert patience_stop(figures, 2) == 4  # #1 kept after 2, unchanged after 3 and 4
    assert patience_stop(figures, 3) == 8  # #4 kept after 5, unchanged over 6, 7, 8
    assert patience_stop(figures, 4) is None  # never four in a row: the whole budget
    # a snapshot docking more starts changes the kept one however coarse it is
    assert patience_stop([f(0.3, 0.98), f(0.3, 0.98), f(0.9), f(0.9)], 2) is None
    with pytest.raises(ValueError, match="patience must be .* ≥ 1, got 0"):
        patience_stop(figures, 0)


def test_final_phase_patience_ends_the_phase_with_the_weights_it_would_have_kept():
    from mowerlib.agent.validation import patience_stop, select_snapshot

    cfg = tiny(phase_thresholds=(None,), phase_max_env_steps=(2_400,), validation_every=5,
               max_episode_steps=60)
    whole = train_curriculum(cfg, progress=False)
    figures = [f for f, _ in whole.snapshots]
    patience = next(p for p in (2, 3, 4) if patience_stop(figures, p) is not None)
    n = patience_stop(figures, patience)
    assert n < len(figures)  # the rule ends this run early: the test means something
    stopped = train_curriculum(dataclasses.replace(cfg, final_phase_patience=patience),
                               progress=False)  # fmt: skip
    assert len(stopped.snapshots) == n and stopped.env_steps < whole.env_steps
    record = stopped.phases[-1]
    assert record.stopped_by_patience and not whole.phases[-1].stopped_by_patience
    assert stopped.summary()["phases"][-1]["stopped_by_patience"] is True
    assert "stopped_by_patience" not in whole.summary()["phases"][-1]  # as before the option
    assert f"has not changed over {patience} validations" in record.message
    assert [f for f, _ in stopped.snapshots] == figures[:n]  # the same run up to the stop
    kept = whole.snapshots[select_snapshot(figures[:n])][1]
    for name, tensor in stopped.agent.online.state_dict().items():
        assert torch.equal(tensor, kept[name]), name
    with pytest.raises(ValueError, match="final_phase_patience .* got 0"):
        tiny(final_phase_patience=0)
    with pytest.raises(ValueError, match="select_best_policy=False"):
        tiny(final_phase_patience=5, select_best_policy=False)
