"""The evaluation's two heavy stages timed on this tree and on an earlier revision, interleaved.

    .venv/bin/python benchmarks/evaluation_speed.py --base-tree /tmp/rev740 --rounds 1 \\
        --json results/benchmarks/evaluation_speed.json

The base revision is a git worktree (`git worktree add /tmp/rev740 740e3d5`), run from there
(PYTHONPATH and working directory) with this tree's interpreter and packages. Both revisions
are given the same files: this tree's agent and detectors (absolute paths), so the work is
the same and the trials can be compared byte for byte (`same_trials`). Each stage is one
process of its own, run on the base and on this tree in turn — base first in odd rounds,
this tree first in even ones — so a drift in the machine's load falls on both alike.

Stages (each revision with its own defaults for how to run the trials):
- `vision_loop`: paper90 through the closed loop in the kinematic world — the field
  detector on rendered field frames, the default reality model, the committed agent
  (`run("paper90", "kinematic", agent, detector=..., reality="default")`; a base revision
  without `run`: `evaluate_agent` over the same `LoopSetup`; this tree steps the trials
  together and spreads them over its CPUs);
- `mujoco`: paper90 in the MuJoCo world with the MuJoCo detector (`run(..., "mujoco", ...)`;
  a base revision: `evaluate_in_mujoco`).

A figure is the median over the rounds of the trials' wall clock inside the process (loading
the agent and detector included, interpreter start not), with the process's CPU seconds
(its children's, the workers', included); the ratio is base / this tree (> 1: this tree is
faster). The machine's load average is recorded before each run: on a machine shared with
other jobs both times grow, and the ratio is the steadier figure.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable

VISION = r"""
import json, sys, time
t0 = time.perf_counter()
agent, detector, out = sys.argv[1:4]
try:
    from mowerlib.evaluate import run
except ImportError:  # the base revision: evaluate_agent over a LoopSetup
    run = None
if run is not None:
    from mowerlib.control import ControlConfig
    s = run("paper90", "kinematic", agent, detector=detector, reality="default",
            control=ControlConfig(), out_dir=out).summary
else:
    from mowerlib.evaluate import LoopSetup, evaluate_agent
    from mowerlib.reality import load_reality
    setup = LoopSetup(detector=detector, reality=load_reality("default"))
    s = evaluate_agent(agent, "paper90", out, setup=setup, runner="loop")
t1 = time.perf_counter()
"""

MUJOCO = r"""
import json, os, sys, time
os.environ.setdefault("MUJOCO_GL", "egl")
t0 = time.perf_counter()
agent, detector, out = sys.argv[1:4]
try:
    from mowerlib.evaluate import run
except ImportError:  # the base revision's places
    run = None
if run is not None:
    s = run("paper90", "mujoco", agent, detector=detector, out_dir=out).summary
else:
    from mowerlib.world.mujoco.evaluate import evaluate_in_mujoco, mujoco_setup
    s = evaluate_in_mujoco(mujoco_setup(detector), out, agent=agent)
t1 = time.perf_counter()
"""

TAIL = r"""
print(json.dumps({"trials_s": t1 - t0, "success_rate": s["success_rate"],
                  "n_trials": s["n_trials"]}))
"""
STAGES = {"vision_loop": (VISION + TAIL, "detector-field.pt"),
          "mujoco": (MUJOCO + TAIL, "detector-mujoco.pt")}  # fmt: skip


def _load() -> float:
    return os.getloadavg()[0]


def _run(stage: str, tree: Path, out: Path) -> dict:
    code, detector = STAGES[stage]
    env = {**os.environ, "PYTHONPATH": str(tree), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load, start = _load(), time.perf_counter()
    done = subprocess.run([PY, "-c", code, str(ROOT / "results" / "agent.pt"),
                           str(ROOT / "results" / detector), str(out)], cwd=tree, env=env,
                          capture_output=True, text=True)  # fmt: skip
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise RuntimeError(f"{stage} failed in {tree} (exit {done.returncode}):\n{done.stderr}")
    record = json.loads(done.stdout.strip().splitlines()[-1])
    trials = out / "trials.csv"
    return {**record, "process_s": wall, "load_average_1min": load,
            "cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
            "trials_sha256": hashlib.sha256(trials.read_bytes()).hexdigest()}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--base-tree", type=Path, required=True, help="a worktree of the base")
    p.add_argument("--rounds", type=int, default=1)
    p.add_argument("--stages", nargs="+", default=list(STAGES), choices=list(STAGES))
    p.add_argument("--json", type=Path, default=ROOT / "results/benchmarks/evaluation_speed.json")
    args = p.parse_args(argv)
    base = args.base_tree.resolve()
    git = ["git", "-C"]
    revs = {
        "base": subprocess.run(
            [*git, str(base), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip(),
        "this": subprocess.run(
            [*git, str(ROOT), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip(),
    }
    runs: dict[str, dict[str, list]] = {s: {"base": [], "this": []} for s in args.stages}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for stage in args.stages:
                order = ("base", "this") if r % 2 == 0 else ("this", "base")
                for who in order:
                    out = Path(tmp) / f"{stage}-{who}-{r}"
                    rec = _run(stage, base if who == "base" else ROOT, out)
                    runs[stage][who].append(rec)
                    print(f"round {r} {stage} {who}: {rec['trials_s']:.1f} s "
                          f"(cpu {rec['cpu_s']:.1f} s, load {rec['load_average_1min']:.1f})",
                          flush=True)  # fmt: skip
    stages = {}
    for stage, by in runs.items():
        med = {w: statistics.median(x["trials_s"] for x in by[w]) for w in by}
        cpu = {w: statistics.median(x["cpu_s"] for x in by[w]) for w in by}
        stages[stage] = {
            "base_s": med["base"], "this_s": med["this"], "ratio": med["base"] / med["this"],
            "base_cpu_s": cpu["base"], "this_cpu_s": cpu["this"],
            "cpu_ratio": cpu["base"] / cpu["this"],
            "same_trials": len({x["trials_sha256"] for w in by for x in by[w]}) == 1,
            "runs": by,
        }  # fmt: skip
    record = {
        "what": "90 trials per stage (paper90): the trials' wall clock in a process of its own, "
                "median over rounds, on the base revision and on this tree, interleaved",
        "command": "python benchmarks/evaluation_speed.py --base-tree <a worktree of "
        f"{revs['base']}> --rounds {args.rounds} --stages {' '.join(args.stages)}",
        "base_revision": revs["base"], "this_revision": revs["this"],
        "base_tree": "a git worktree of the base revision (outside the repository)",
        "files": {"agent": "results/agent.pt", "vision_loop": "results/detector-field.pt",
                  "mujoco": "results/detector-mujoco.pt"},
        "cpus": len(os.sched_getaffinity(0)), "rounds": args.rounds,
        "machine_note": "a machine that may be shared with other jobs: each run's "
                        "load_average_1min says how loaded it was; the ratio is steadier "
                        "than either time",
        "stages": stages,
    }  # fmt: skip
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(record, indent=2) + "\n")
    for stage, s in stages.items():
        print(
            f"{stage}: base {s['base_s']:.1f} s, this {s['this_s']:.1f} s, ratio "
            f"{s['ratio']:.2f} (cpu ratio {s['cpu_ratio']:.2f}), same trials {s['same_trials']}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
