"""The agent-tuning rule (benchmarks/tuning/decide.py) on rows shaped as agents.py writes them,
and on the committed records whose decisions the docstrings cite."""

import importlib.util
import json

import numpy as np
import pytest

from mowerlib.results import PROJECT_ROOT

_spec = importlib.util.spec_from_file_location(
    "decide", PROJECT_ROOT / "benchmarks" / "tuning" / "decide.py")
decide = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(decide)


def _rows(family, success, mae_x, mae_theta, seeds=(0, 1, 2, 3, 4), mae_y=0.3):
    table = {"mae": {"x_cm": mae_x, "y_cm": mae_y, "theta_deg": mae_theta},
             "max_abs": {"x_cm": 2 * mae_x, "theta_deg": 3 * mae_theta}}
    return [{"family": family, "agent_seed": s, "loop": loop,
             "per_seed": [{"success_rate": success, "table1": table}]}
            for s in seeds for loop in ("default", "plain")]


def test_a_variant_replaces_the_default_only_when_it_docks_no_fewer_and_both_maes_are_lower():
    base = _rows("default", 1.0, 0.42, 1.0)
    assert decide.decide(base + _rows("v", 1.0, 0.40, 0.9), "default", "v")["replaces_default"]
    assert not decide.decide(base + _rows("v", 1.0, 0.43, 0.5), "default", "v")[
        "replaces_default"]  # X not lower
    assert not decide.decide(base + _rows("v", 0.999, 0.30, 0.5), "default", "v")[
        "replaces_default"]  # one start fewer


def test_the_rule_needs_the_same_five_agent_seeds_and_known_families():
    base = _rows("default", 1.0, 0.42, 1.0)
    with pytest.raises(ValueError, match=r"agent seeds \[0, 1, 2, 3, 4\]"):
        decide.decide(base + _rows("v", 1.0, 0.4, 0.9, seeds=(0, 1, 2)), "default", "v")
    with pytest.raises(ValueError, match="no 'default'-loop rows for family 'w'"):
        decide.decide(base, "default", "w")


@pytest.mark.parametrize("records, default, variant", [
    (["training_box_five_agents.json"], "wide box", "paper box"),
    (["agent_defaults_no_lr_decay_five.json"], "default", "no lr decay"),
    (["agent_defaults_perturbed_five.json", "agent_defaults_no_lr_decay_five.json"],
     "default", "perturbed readings"),
    (["phase_thresholds_five.json"], "default", "every phase to budget"),
    (["observation_commands_dynamics.json"], "paper sim", "commands"),
    (["observation_commands.json"], "paper sim", "commands"),
])
def test_the_committed_five_seed_records_keep_the_defaults(records, default, variant):
    rows = [r for name in records
            for r in json.loads((PROJECT_ROOT / "results" / "tuning" / name).read_text())["rows"]]
    verdict = decide.decide(rows, default, variant)
    assert not verdict["replaces_default"]
    assert verdict["figures"][default]["default"]["success_rate"] == 1.0


def test_a_cheaper_variant_may_lose_at_most_its_margin_on_either_mae():
    base = _rows("default", 1.0, 0.40, 1.0)
    cheaper = lambda rows: decide.decide_cheaper(base + rows, "default", "v", 0.05)  # noqa: E731
    assert cheaper(_rows("v", 1.0, 0.42, 1.05))["replaces_default"]  # +5 % on both: still in
    assert not cheaper(_rows("v", 1.0, 0.43, 0.5))["replaces_default"]  # X +7.5 %
    assert not cheaper(_rows("v", 1.0, 0.30, 1.06))["replaces_default"]  # θ +6 %
    assert not cheaper(_rows("v", 0.999, 0.30, 0.5))["replaces_default"]  # one start fewer


def test_the_shorter_final_phase_does_not_replace_the_default():
    """results/tuning/final_phase_3m.json by its rule (RULES.md): X 7.8 % above, θ lower."""
    record = json.loads((PROJECT_ROOT / "results" / "tuning" / "final_phase_3m.json").read_text())
    verdict = decide.decide_cheaper(record["rows"], "default", "final 3M", 0.05)
    assert not verdict["replaces_default"]
    assert verdict["checks"] == {"success_not_lower": True, "mae_x_within_margin": False,
                                 "mae_theta_within_margin": True}  # fmt: skip
    assert round(verdict["ratios"]["mae_x"], 3) == 1.078


def test_the_command_aware_agents_dock_every_plain_loop_start_the_default_ones_do_not():
    """What the command-aware agents were built for, reported beside the verdict (RECORDS.md):
    through the paper's plain loop every agent seed docks every start, in both worlds."""
    for name in ("observation_commands.json", "observation_commands_dynamics.json"):
        rows = json.loads((PROJECT_ROOT / "results" / "tuning" / name).read_text())["rows"]
        plain = {(r["family"], r["agent_seed"]): r["success_rate"]
                 for r in rows if r["loop"] == "plain"}  # fmt: skip
        assert [plain["commands", seed] for seed in range(5)] == [1.0] * 5
        assert np.mean([plain["paper sim", seed] for seed in range(5)]) < 0.85


def _loop_record(values: dict, agents=5, seeds=(11, 12, 13)):
    """A loop.py-shaped record: per value (success, MAE X, MAE θ) for every agent and seed."""
    rows = [{"value": value, "per_seed": [
        {"agent": f"seed={a}/agent.pt", "seed": s, "success_rate": success,
         "table1": {"mae": {"x_cm": x, "theta_deg": t},
                    "max_abs": {"x_cm": 2 * x, "theta_deg": 3 * t}}}
        for a in range(agents) for s in seeds]} for value, (success, x, t) in values.items()]
    return {"field": "slow_zone_mode", "detector": "results/detector-field.pt", "rows": rows}


def test_the_loop_rule_needs_no_worse_everywhere_and_better_somewhere():
    def verdict(variant, **kw):
        record = _loop_record({"a": (1.0, 0.40, 1.0), "b": variant}, **kw)
        return decide.decide_loop(record, "a", "b")["replaces_default"]

    assert verdict((1.0, 0.40, 0.9))  # a tie on X, θ lower
    assert verdict((1.0, 0.39, 1.0))
    assert not verdict((1.0, 0.40, 1.0))  # the same trials: nothing gained
    assert not verdict((1.0, 0.41, 0.5))  # X higher
    assert not verdict((0.99, 0.30, 0.5))  # fewer docked
    with pytest.raises(ValueError, match="same five agents"):
        verdict((1.0, 0.3, 0.5), agents=3)
    with pytest.raises(ValueError, match=r"slow_zone_mode = 'c' must be one row.*\['a', 'b'\]"):
        decide.decide_loop(_loop_record({"a": (1, 1, 1), "b": (1, 1, 1)}), "a", "c")


def test_the_loop_rule_refuses_a_study_under_a_changed_reality():
    record = _loop_record({"a": (1.0, 0.40, 1.0), "b": (1.0, 0.30, 0.9)})
    assert decide.decide_loop({**record, "reality": "default"}, "a", "b")["replaces_default"]
    harsh = {**record, "reality": {"default": {"drop_probability": 0.4}}}
    with pytest.raises(ValueError, match="judges records made under the default reality"):
        decide.decide_loop(harsh, "a", "b")


def test_loop_records_pool_only_one_protocol():
    a = {**_loop_record({"a": (1.0, 0.40, 1.0)}), "n": 50, "seeds": [11, 12, 13]}
    b = {**_loop_record({"b": (1.0, 0.40, 0.9)}), "n": 50, "seeds": [11, 12, 13]}
    assert decide.decide_loop(decide.pooled_loop_record([a, b]), "a", "b")["replaces_default"]
    with pytest.raises(ValueError, match="differ in 'n': 50 and 100"):
        decide.pooled_loop_record([a, {**b, "n": 100}])


def test_a_baseline_record_gives_the_default_row_of_another_field():
    base = {**_loop_record({"keep": (1.0, 0.40, 1.0), "other": (0.5, 9, 9)}), "default": "keep"}
    gate = {**_loop_record({0: (1.0, 0.40, 1.1)}), "field": "gate_jump_m", "default": 0.15}
    record = decide.pooled_loop_record([gate], baseline=base)
    assert [r["value"] for r in record["rows"]] == [0, 0.15]
    verdict = decide.decide_loop(record, 0.15, 0)
    assert verdict["figures"]["0.15"]["mae_theta_deg"] == 1.0 and not verdict["replaces_default"]


TRAINER_STARTS = "random_trainer_validation"  # the trainer's own 1,024 training-box starts


def test_every_tuning_record_names_random_starts_from_the_validation_seeds():
    """No record under results/tuning/ comes from the paper90 grid or a run seed: each names
    a random-start protocol and the validation seeds (the tuning rule of RULES.md), or the
    trainer's own validation starts (`GreedyValidation`, random, seeded by the agent seed),
    for a study of the final phase's snapshots."""
    records = sorted((PROJECT_ROOT / "results" / "tuning").glob("**/*.json"))
    assert len(records) >= 20
    for path in records:
        record = json.loads(path.read_text())
        assert record["protocol"].startswith("random"), (path.name, record["protocol"])
        if record["protocol"] == TRAINER_STARTS:  # what select_snapshot picks from
            assert record["seeds"] == "each agent seed s: GreedyValidation seed [s, 5]", path
            continue
        assert record["seeds"] == [11, 12, 13], (path.name, record["seeds"])


def test_a_plain_loop_variant_must_lower_mae_y_and_keep_x_and_theta_within_its_margin():
    base = _rows("commands", 1.0, 0.40, 1.0, mae_y=4.0)
    judge = lambda rows: decide.decide_plain_y(base + rows, "commands", "v", 0.05)  # noqa: E731
    assert judge(_rows("v", 1.0, 0.42, 1.05, mae_y=1.5))["replaces_default"]
    assert not judge(_rows("v", 1.0, 0.40, 1.0, mae_y=4.0))["replaces_default"]  # Y not lower
    assert not judge(_rows("v", 1.0, 0.43, 1.0, mae_y=1.5))["replaces_default"]  # X +7.5 %
    assert not judge(_rows("v", 0.999, 0.40, 1.0, mae_y=1.5))["replaces_default"]
    assert not judge(_rows("v", 1.0, 0.40, 1.06, mae_y=1.5))["replaces_default"]  # θ +6 %
    no_y = _rows("v", 1.0, 0.40, 1.0)
    for row in no_y:
        row["per_seed"][0]["table1"]["mae"].pop("y_cm", None)  # the rows share one table
    with pytest.raises(ValueError, match="family 'v'.*no MAE Y"):
        judge(no_y)


def test_coasting_at_the_line_replaces_the_command_aware_recipe_for_the_plain_loop():
    """results/tuning/coast_at_line.json by its rule (RULES.md, "Coasting at the line")."""
    record = json.loads((PROJECT_ROOT / "results" / "tuning" / "coast_at_line.json").read_text())
    verdict = decide.decide_plain_y(record["rows"], "commands", "coast", 0.05)
    assert verdict["replaces_default"], verdict["checks"]
    plain = verdict["figures"]["coast"]["plain"]
    assert plain["success_rate"] == 1.0 and 1.4 < plain["mae_y_cm"] < 1.6  # the stop rule's floor


def test_a_slower_slowest_speed_does_not_replace_the_coasting_recipe():
    """results/tuning/slow_speed.json by its rule (RULES.md, "A slower slowest speed")."""
    record = json.loads((PROJECT_ROOT / "results" / "tuning" / "slow_speed.json").read_text())
    verdict = decide.decide_plain_y(record["rows"], "coast", "slow", 0.05)
    assert not verdict["replaces_default"]
    assert not verdict["checks"]["mae_y_lower"] and not verdict["checks"]["mae_x_within_margin"]
    plain_y = {r["agent_seed"]: r["mean"]["mae.y_cm"] for r in record["rows"]
               if r["family"] == "slow" and r["loop"] == "plain"}  # fmt: skip
    assert sorted(s for s, y in plain_y.items() if y < 0.934) == [0, 1, 2, 4]  # the paper's


def test_the_slowest_speed_in_place_of_0_05_does_not_replace_the_coasting_recipe():
    """results/tuning/slow_speed_three.json by its rule (RULES.md, "The slowest speed in place
    of 0.05 m/s")."""
    record = json.loads((PROJECT_ROOT / "results" / "tuning" / "slow_speed_three.json").read_text())
    verdict = decide.decide_plain_y(record["rows"], "coast", "slow3", 0.05)
    assert not verdict["replaces_default"]
    assert not any(verdict["checks"].values()), verdict["checks"]
    plain = {r["agent_seed"]: r for r in record["rows"]
             if r["family"] == "slow3" and r["loop"] == "plain"}  # fmt: skip
    assert sorted(s for s, r in plain.items() if r["mean"]["mae.y_cm"] < 0.934) == [0, 1, 3]
    assert sorted(s for s, r in plain.items() if r["success_rate"] < 1.0) == [2, 4]


def test_drive_dynamics_with_the_command_aware_observation_do_not_replace_the_defaults():
    """results/tuning/dynamics_commands_dynamics.json by its rule (RULES.md, "Drive dynamics
    with the command-aware observation"): with dynamics the agent rule fails on both MAEs."""
    path = PROJECT_ROOT / "results" / "tuning" / "dynamics_commands_dynamics.json"
    record = json.loads(path.read_text())
    assert record["dynamics"] == "mujoco-ranges"
    verdict = decide.decide(record["rows"], "paper sim", "dyncmd")
    assert not verdict["replaces_default"]
    variant = verdict["figures"]["dyncmd"]["default"]
    default = verdict["figures"]["paper sim"]["default"]
    assert variant["success_rate"] >= default["success_rate"] == 1.0  # it docks, less precisely
    assert variant["mae_theta_deg"] > default["mae_theta_deg"]
    assert variant["mae_x_cm"] > default["mae_x_cm"]
