"""Sweeps on Ray (`mowerlib sweep`): a local Ray on loopback, resuming, failures, a two-node
cluster that loses a node. Ray runs inside a network and process namespace of the test's
own (`unshare`), so every server it starts listens on 127.0.0.1 and every process it starts
ends with the test."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mowerlib.results import PROJECT_ROOT
from mowerlib.sweep import SweepSpec, load_spec, point_id, run_sweep

AGENT = PROJECT_ROOT / "results" / "agent.pt"
LOOPBACK = ("127.0.0.1:", "::ffff:127.0.0.1:")


def in_namespace(*argv, timeout=900):
    """`argv` in a fresh network namespace (only `lo`) and PID namespace."""
    cmd = ["unshare", "--net", "--pid", "--fork", "--mount-proc", "sh", "-c",
           'ip link set lo up && exec "$@"', "sh", *map(str, argv)]  # fmt: skip
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def evaluate_spec(tmp_path, seeds, n=20, **params):
    spec = {"name": "evals", "stages": ["evaluate"], "grid": {"seed": seeds},
            "params": {"evaluate": {"agent": str(AGENT), "protocol": "random", "n": n,
                                    "reality": "default", **params}},
            "max_retries": 2, "aggregate": "table1"}  # fmt: skip
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(spec))
    return path


def run_in_process(tmp_path, spec: dict, name: str = "out") -> dict:
    """`spec` written to `<name>.json` and swept one task after another in this process."""
    (tmp_path / f"{name}.json").write_text(json.dumps(spec))
    return run_sweep(load_spec(tmp_path / f"{name}.json"), tmp_path / name, sequential=True,
                     progress=False)  # fmt: skip


def finished_stage(sweep: Path, seed: int, stage: str, source: Path, name: str) -> None:
    """A finished `stage` of the point {seed} in the sweep folder `sweep`, holding a copy
    of `source` as its figure `name` (what `from_sweep` reads)."""
    import shutil

    folder = sweep / "points" / point_id({"seed": seed}) / stage
    folder.mkdir(parents=True)
    shutil.copyfile(source, folder / name)
    (folder / "record.json").write_text(json.dumps(
        {"stage": stage, "status": "finished", "figures": {stage: name}}))


def test_spec_errors_say_what_is_wrong(tmp_path):
    with pytest.raises(ValueError, match="stages must be some of"):
        SweepSpec("x", ("teleport",), {"seed": [0]})
    with pytest.raises(ValueError, match="grid.seed must be a non-empty list"):
        SweepSpec("x", ("agent",), {"seed": []})
    with pytest.raises(ValueError, match="params for stages not in the sweep"):
        SweepSpec("x", ("agent",), {"seed": [0]}, params={"evaluate": {}})
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nstages: [agent]\ngrid: {seed: [0]}\nworkers: 9\n")
    with pytest.raises(ValueError, match=r"bad.yaml: unknown keys \['workers'\]"):
        load_spec(bad)
    assert point_id({"seed": 3}) == point_id({"seed": 3}) != point_id({"seed": 4})
    assert SweepSpec("x", ("agent",), {"seed": [0, 1], "level": [1, 2]}).points() == [
        {"level": 1, "seed": 0}, {"level": 1, "seed": 1}, {"level": 2, "seed": 0},
        {"level": 2, "seed": 1}]  # fmt: skip


def test_a_failing_point_is_reported_and_the_rest_go_on(tmp_path):
    """Sequential runner: a point whose agent does not exist fails after its retries, with
    the error; the others finish; a rerun skips the finished and retries the failed."""
    spec = load_spec(evaluate_spec(tmp_path, [0, 1], n=5))
    grid = {"seed": [0, 1], "evaluate.agent": [str(AGENT), str(tmp_path / "nope.pt")]}
    bad = SweepSpec(spec.name, spec.stages, grid, spec.params, max_retries=1,
                    aggregate="table1")  # fmt: skip
    first = run_sweep(bad, tmp_path / "out", sequential=True, progress=False)
    assert (first["tasks"], first["finished"], first["failed"]) == (4, 2, 2)
    failed = [t for t in first["per_task"] if t["status"] == "failed"]
    assert all(t["point"]["evaluate.agent"].endswith("nope.pt") and "nope.pt" in t["error"]
               for t in failed)  # fmt: skip
    assert not any(p.name.startswith(".") for p in (tmp_path / "out" / "points").rglob("*"))
    assert first["n_seeds"] == 2  # the two that finished
    again = run_sweep(bad, tmp_path / "out", sequential=True, progress=False)
    assert (again["skipped"], again["failed"]) == (2, 2)  # finished work is not redone


def test_local_ray_on_loopback_runs_the_smoke_sweep_and_resumes(tmp_path):
    """The command as a user runs it: its default `--network loopback` puts the local Ray
    in a namespace with only 127.0.0.1."""
    out = tmp_path / "smoke"
    argv = [sys.executable, "-m", "mowerlib.cli", "sweep", PROJECT_ROOT / "sweeps" / "smoke.yaml",
            "--out", out, "--num-cpus", 2, "--quiet"]  # fmt: skip
    run = subprocess.run(list(map(str, argv)), capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["tasks"], summary["finished"], summary["failed"]) == (4, 4, 0)
    assert summary["n_seeds"] == 2
    cells = summary["table1"]["mae"]["x_cm"]
    assert cells["ci_low"] <= cells["mean"] <= cells["ci_high"] and len(cells["values"]) == 2
    assert all(r["node"] and r["seconds"] > 0 for r in summary["per_task"])
    from mowerlib.reproduction import FLOATING_POINT_PINS  # set by the command, for its workers

    assert summary["floating_point_pins"] == FLOATING_POINT_PINS  # every task's, in its worker
    for record in out.glob("points/*/*/record.json"):
        assert json.loads(record.read_text())["floating_point_pins"] == FLOATING_POINT_PINS
    listening = summary["cluster"]["listening"]
    assert listening and all(a.startswith(LOOPBACK) for a in listening), listening
    rerun = subprocess.run(list(map(str, argv)), capture_output=True, text=True, timeout=900)
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    again = json.loads((out / "summary.json").read_text())
    assert (again["skipped"], again["finished"]) == (4, 0)
    assert again["nodes"] == summary["nodes"] and again["nodes_this_run"] == []
    assert "on 0 node(s)" in rerun.stdout
    assert summary["cluster"]["ray_used"] and not again["cluster"]["ray_used"]  # none started
    assert again["table1"] == summary["table1"] and again["aggregate"] == "table1"


CLUSTER = r'''
import json, os, signal, subprocess, sys, time
from pathlib import Path
import psutil, ray

tmp, spec = Path(sys.argv[1]), sys.argv[2]
ray_bin = str(Path(sys.executable).parent / "ray")
port = 6390
common = ["--node-ip-address=127.0.0.1", "--num-cpus=1", "--disable-usage-stats"]
subprocess.run([ray_bin, "start", "--head", f"--port={port}", "--include-dashboard=false",
                *common], check=True, capture_output=True)
subprocess.run([ray_bin, "start", f"--address=127.0.0.1:{port}", '--resources={"second": 1}',
                *common], check=True, capture_output=True)
ray.init(address=f"127.0.0.1:{port}", log_to_driver=False)
second = [n["NodeID"] for n in ray.nodes() if n["Alive"] and "second" in n["Resources"]][0]
nodes = len([n for n in ray.nodes() if n["Alive"]])
ray.shutdown()
out = tmp / "out"
sweep = subprocess.Popen([sys.executable, "-m", "mowerlib.cli", "sweep", spec, "--out", str(out),
                          "--address", f"127.0.0.1:{port}", "--quiet"],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
killed = None
deadline = time.monotonic() + 300
while killed is None and time.monotonic() < deadline and sweep.poll() is None:
    done = [json.loads(p.read_text()) for p in out.glob("points/*/*/record.json")]
    if any(r["node"] == second for r in done):
        for p in psutil.process_iter(["name", "cmdline"]):
            line = " ".join(p.info["cmdline"] or [])
            if "raylet" in (p.info["name"] or "") and "second" in line:
                p.kill()
                killed = p.pid
    time.sleep(0.2)
log, _ = sweep.communicate(timeout=600)
(tmp / "result.json").write_text(json.dumps({"second": second, "nodes_up": nodes,
    "killed": killed, "returncode": sweep.returncode, "log": log[-3000:],
    "listening": sorted({f"{c.laddr.ip}:{c.laddr.port}" for c in psutil.net_connections("tcp")
                         if c.status == psutil.CONN_LISTEN})}))
'''


def test_sigterm_to_the_sweep_ends_every_process_it_started(tmp_path):
    """`kill PID` of a running `mowerlib sweep` ends its loopback namespace: Ray's servers
    and workers go with it, and no task's folder is left half written (an interrupted task
    leaves only its temporary folder)."""
    import signal
    import time

    import psutil

    spec = evaluate_spec(tmp_path, [0, 1, 2, 3], n=400)
    sweep = subprocess.Popen([sys.executable, "-m", "mowerlib.cli", "sweep", str(spec), "--out",
                              str(tmp_path / "out"), "--num-cpus", "2", "--quiet"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    started, deadline = [], time.monotonic() + 120
    while time.monotonic() < deadline:
        started = psutil.Process(sweep.pid).children(recursive=True)
        if any("ray::" in " ".join(p.cmdline()) for p in started if p.is_running()):
            break  # a Ray worker runs a task
        time.sleep(0.5)
    assert any(p.name() in ("raylet", "gcs_server") for p in started), started
    sweep.send_signal(signal.SIGTERM)
    sweep.wait(timeout=30)
    gone, alive = psutil.wait_procs(started, timeout=30)
    assert alive == [], alive
    finals = list((tmp_path / "out").glob("points/*/evaluate"))  # renamed when complete
    assert all((d / "record.json").is_file() for d in finals), finals


def test_a_two_node_cluster_on_loopback_finishes_after_losing_a_node(tmp_path):
    script = tmp_path / "cluster.py"
    script.write_text(CLUSTER)
    spec = evaluate_spec(tmp_path, list(range(8)), n=20)
    run = in_namespace(sys.executable, script, tmp_path, spec)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-3000:]
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["nodes_up"] == 2 and result["killed"], result
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert result["returncode"] == 0, result["log"]
    assert (summary["tasks"], summary["finished"], summary["failed"]) == (8, 8, 0)
    nodes = {r["node"] for r in summary["per_task"]}
    assert result["second"] in nodes and len(nodes) == 2  # tasks ran on both nodes
    records = list((tmp_path / "out" / "points").glob("*/evaluate/record.json"))
    assert len(records) == 8  # nothing lost: every point's results are on disk
    assert all(a.startswith(LOOPBACK) for a in result["listening"]), result["listening"]


def test_the_shipped_specs_load_and_the_robustness_cases_are_the_factors(monkeypatch):
    from mowerlib.robustness import FACTORS

    monkeypatch.chdir(PROJECT_ROOT)
    specs = {p.stem: load_spec(p) for p in (PROJECT_ROOT / "sweeps").glob("*.yaml")}
    assert {"smoke", "multiseed", "robustness"} <= set(specs)
    robust = specs["robustness"]
    cases = {(c["factor"], c["level"]) for c in robust.grid["cases"]}
    assert cases == {(f, lv) for f, spec in FACTORS.items() for lv in spec["levels"]}
    assert len(robust.points()) == 2 * len(cases)  # × the two controllers
    assert Path(robust.params["evaluate"]["agent"]) == AGENT  # resolved from the start folder
    assert specs["multiseed"].stages == ("detector", "agent", "perfect", "evaluate")
    assert len(specs["multiseed"].points()) >= 5


def test_the_agent_stage_passes_a_tuning_points_settings(monkeypatch, tmp_path):
    """The stage calls the library (`mowerlib.agent.train`) with the config `mowerlib train
    --seed 2 --train-reality default --set ...` would build, not an argv."""
    import mowerlib.agent
    from mowerlib.agent import CurriculumConfig
    from mowerlib.reality import load_reality
    from mowerlib.sweep import stages

    seen = []
    monkeypatch.setattr(mowerlib.agent, "train", lambda out, config, progress: seen.append(
        (out, config, progress)))  # fmt: skip
    point = {"seed": 2, "set": {"dqn.tau": 0.005}}
    record = stages.stage_agent(point, {"set": {"perturb_readings": True},
                                        "train_reality": "default"}, {}, tmp_path)  # fmt: skip
    (out, config, progress), = seen
    assert out == tmp_path / "agent.pt" and record == {"agent": "agent.pt"} and not progress
    expected = CurriculumConfig.for_run(2, train_reality=load_reality("default")).with_settings(
        {"perturb_readings": True, "dqn.tau": 0.005})
    assert config == expected and config.dqn.tau == 0.005 and config.dqn.seed == 2
    assert config.perturb_readings and config.train_reality == load_reality("default")


def test_no_stage_goes_through_the_command_line():
    from mowerlib.results import PROJECT_ROOT as root

    text = (root / "mowerlib" / "sweep" / "stages.py").read_text()
    assert "cli.main" not in text and "mowerlib.cli" not in text


def test_the_mujoco_stage_runs_the_held_out_world_and_is_the_table(tmp_path):
    """A spec of `mujoco` stages alone: each point's trials run in the MuJoCo world (its
    world.json written), seeded by the point, and the aggregate's table is theirs."""
    spec = {"name": "mj", "stages": ["mujoco"], "grid": {"seed": [0, 1]},
            "params": {"mujoco": {"agent": str(AGENT), "protocol": "random", "n": 2,
                                  "reality": "default"}},
            "max_retries": 0, "aggregate": "table1"}  # fmt: skip
    summary = run_in_process(tmp_path, spec)
    assert (summary["tasks"], summary["finished"]) == (2, 2), summary["per_task"]
    assert summary["n_seeds"] == 2 and summary["success"]["n"] == 4
    records = [json.loads((Path(t["dir"]) / "summary.json").read_text())
               for t in summary["per_task"]]  # fmt: skip
    assert all(r["runner"] == "mujoco" and r["n_trials"] == 2 for r in records)
    assert records[0]["seed"] != records[1]["seed"]
    assert all((Path(t["dir"]) / "world.json").is_file() for t in summary["per_task"])
    per_seed = [r["table1"]["max_abs"]["x_cm"] for r in records]
    assert summary["table1"]["max_abs"]["x_cm"]["values"] == per_seed


def test_from_sweep_reuses_a_sweeps_agents_and_a_variation_grid_aggregates_per_group(tmp_path):
    """`from_sweep` takes each seed's agent from another sweep's finished agent stage
    (not trained again); a grid over seed × variation gives one Table I per variation,
    each over its seeds; a seed with no agent there is refused, naming the folder."""
    trained = tmp_path / "trained"
    for seed in (0, 1):
        finished_stage(trained, seed, "agent", AGENT, "agent.pt")
    spec = {"name": "var", "stages": ["mujoco"],
            "grid": {"seed": [0, 1], "variation": ["heavy", "wheel_asymmetry"]},
            "params": {"mujoco": {"from_sweep": str(trained), "protocol": "random", "n": 1,
                                  "reality": "default", "detector": "none"}},
            "max_retries": 0, "aggregate": "table1"}  # fmt: skip
    summary = run_in_process(tmp_path, spec)
    assert (summary["tasks"], summary["finished"]) == (4, 4), summary["per_task"]
    groups = summary["groups"]
    assert sorted(groups) == ["variation=heavy", "variation=wheel_asymmetry"]
    assert all(g["n_seeds"] == 2 and g["seeds"] == [0, 1] for g in groups.values())
    worlds = {t["point"]["variation"]: json.loads((Path(t["dir"]) / "world.json").read_text())
              for t in summary["per_task"]}  # fmt: skip
    assert worlds["heavy"]["physics"]["chassis_mass_kg"] == 25.5
    assert worlds["wheel_asymmetry"]["physics"]["wheel_radius_asymmetry"] == 0.03
    spec["grid"] = {"seed": [2]}
    broken = run_in_process(tmp_path, spec, "out2")
    assert broken["finished"] == 0
    assert "no finished agent stage for seed 2" in json.dumps(broken["per_task"])


def test_from_sweep_supplies_the_detector_and_a_point_runs_the_papers_plain_loop(tmp_path):
    """The evaluate stage takes the seed's detector from `from_sweep` too; `loop: plain` runs
    the paper's loop (`ControlConfig.plain`), the default loop otherwise; a bad loop is
    refused naming it."""
    trained = tmp_path / "trained"
    finished_stage(trained, 0, "agent", AGENT, "agent.pt")
    finished_stage(trained, 0, "detector", PROJECT_ROOT / "results" / "detector-field.pt",
                   "detector.pt")
    spec = {"name": "loops", "stages": ["evaluate"],
            "grid": {"seed": [0], "cases": [{"controller": "p-controller"}, {"loop": "plain"},
                                            {"loop": "closed"}]},
            "params": {"evaluate": {"from_sweep": str(trained), "protocol": "random", "n": 2,
                                    "reality": "default"}},
            "max_retries": 0, "aggregate": "table1"}  # fmt: skip
    summary = run_in_process(tmp_path, spec)
    by_case = {json.dumps({k: v for k, v in t["point"].items() if k != "seed"}): t
               for t in summary["per_task"]}  # fmt: skip
    bad = by_case['{"loop": "closed"}']
    assert bad["status"] == "failed" and "loop must be 'default' or 'plain'" in bad["error"]
    records = {case: json.loads((Path(t["dir"]) / "summary.json").read_text())
               for case, t in by_case.items() if t["status"] == "finished"}  # fmt: skip
    assert len(records) == 2
    for record in records.values():
        assert record["setup"]["detector"].endswith("detector/detector.pt")
    plain = records['{"loop": "plain"}']["setup"]["control"]
    default = records['{"controller": "p-controller"}']["setup"]["control"]
    assert (plain["stop_rule"], plain["compensate_latency"]) == ("paper", False)
    assert (default["stop_rule"], default["compensate_latency"]) == ("predictive", True)
    assert sorted(summary["groups"]) == ["controller=p-controller", "loop=plain"]


def test_agent_from_sweep_takes_the_agents_from_one_sweep_and_the_detectors_from_another(
    tmp_path,
):
    """`agent_from_sweep` names where the agents come from, `from_sweep` the rest (new
    agents judged with the detectors they are compared under); its absence is named."""
    detectors, agents = tmp_path / "detectors", tmp_path / "agents"
    finished_stage(detectors, 0, "agent", AGENT, "agent.pt")
    finished_stage(detectors, 0, "detector", PROJECT_ROOT / "results" / "detector-field.pt",
                   "detector.pt")  # fmt: skip
    finished_stage(agents, 0, "agent", AGENT, "agent.pt")
    spec = {"name": "mixed", "stages": ["evaluate"], "grid": {"seed": [0]},
            "params": {"evaluate": {"from_sweep": str(detectors), "agent_from_sweep": str(agents),
                                    "protocol": "random", "n": 1, "reality": "default"}},
            "max_retries": 0}  # fmt: skip
    summary = run_in_process(tmp_path, spec)
    assert summary["finished"] == 1, summary["per_task"]
    record = json.loads((Path(summary["per_task"][0]["dir"]) / "summary.json").read_text())
    assert Path(record["agent"]).parts[-5] == "agents"  # …/agents/points/seed=0-…/agent/agent.pt
    assert Path(record["setup"]["detector"]).parts[-5] == "detectors"
    spec["params"]["evaluate"]["agent_from_sweep"] = str(tmp_path / "nowhere")
    broken = run_in_process(tmp_path, spec, "out2")
    assert "agent_from_sweep" in json.dumps(broken["per_task"]) and broken["finished"] == 0


def test_a_detector_stage_names_its_dataset_by_its_recipe_not_a_temporary_folder(tmp_path):
    """The stage runs in a temporary folder renamed when it ends and deletes its images: its
    records and checkpoint name the dataset by what makes it again, and the weights by the
    stage folder's file (no `.tmp-` folder, which no longer exists, nor a random name)."""
    import torch

    spec = {"name": "det", "stages": ["detector"], "grid": {"seed": [3]},
            "params": {"detector": {"style": "sim", "n": 30, "epochs": 1}}}  # fmt: skip
    summary = run_in_process(tmp_path, spec)
    assert summary["finished"] == 1
    folder = tmp_path / "out" / "points" / point_id({"seed": 3}) / "detector"
    dataset = {"style": "sim", "n": 30, "seed": 3, "kept": False}
    evaluation = json.loads((folder / "detector_eval.json").read_text())
    assert evaluation["data"] == dataset and evaluation["weights"] == "detector.pt"
    record = json.loads((folder / "record.json").read_text())
    assert record["figures"]["data"] == dataset and ".tmp-" not in json.dumps(record)
    checkpoint = torch.load(folder / "detector.pt", weights_only=False)
    assert checkpoint["data"] == dataset
    assert sorted(p.name for p in folder.iterdir()) == ["detector.pt", "detector_eval.json",
                                                        "record.json"]  # images deleted


def test_the_summary_names_the_pins_only_when_every_task_computed_under_the_same():
    from types import SimpleNamespace

    from mowerlib.sweep.runner import _task_pins

    pinned, other = {"OMP_NUM_THREADS": "2"}, {"OMP_NUM_THREADS": None}
    tasks = [SimpleNamespace(record={"floating_point_pins": pinned}) for _ in range(3)]
    assert _task_pins(tasks) == pinned
    resumed = [*tasks, SimpleNamespace(record={"floating_point_pins": other})]  # --no-pin
    assert _task_pins(resumed) == "mixed"
    older = [*tasks, SimpleNamespace(record={"figures": {}})]  # a record made before the field
    assert _task_pins(older) == "mixed"
    assert _task_pins([SimpleNamespace(record=None)]) == "mixed"  # nothing ran
