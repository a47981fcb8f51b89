"""The pipeline's stages timed on this tree and on an earlier revision, interleaved.

    .venv/bin/python benchmarks/pipeline_speed.py --base 740e3d5 --rounds 3 \\
        --json results/benchmarks/pipeline_speed.json

The base revision is checked out into a temporary git worktree and run from there
(PYTHONPATH and working directory), with this tree's interpreter and packages. Every stage is
one process of its own, run on the base and on this tree in turn — base first in odd rounds,
this tree first in even ones — so a drift in the machine's speed falls on both alike. Each
stage's figure is the median over the rounds of its wall clock, with its CPU seconds (the
process's and its children's user + system time, which another job on the same cores inflates
less than the wall clock); the ratio is base / this tree (> 1: this tree is faster).

Stages (each revision runs its own defaults):
- `import`: `python -c "import mowerlib"`; `cli_help`: `python -m mowerlib.cli --help`;
- `dqn_updates`: 2,000 Double DQN updates of batch 512 on the paper's network from a replay
  buffer of 100,000 random transitions (mirror augmentation on), also as updates/s by the
  wall clock and by the process's CPU clock (the steadier figure on a loaded machine), on one
  torch thread (what training uses) and, as `dqn_updates_2_threads`, on two (the measurement
  behind that choice);
- `curriculum`: `mowerlib train` with every phase's budget cut to `--phase-env-steps`
  (the same env steps, hence the same number of updates, on both); `curriculum_full`: the
  whole default curriculum of each revision (its own budgets, thresholds and stop rule:
  what notebook 02 runs), seed 0;
- `detector_sim`, `detector_field`: `mowerlib detector train` with the revision's default
  recipe on a small dataset of each style (`--detector-images`, made once with the base's
  generator): the full recipe's time scales with the number of images;
- `test_collection`: `pytest --collect-only -q` over the revision's tests.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mowerlib.results import write_json_atomic

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable

DQN_UPDATES = r"""
import sys, time
import numpy as np
import torch
from mowerlib.agent.dqn import DoubleDQN, DQNConfig
from mowerlib.agent.network import observation_normalization
from mowerlib.agent.replay import ReplayBuffer, mirror_permutation
from mowerlib.core import DockingConfig
from mowerlib.geometry import Geometry

n_updates, threads = int(sys.argv[1]), int(sys.argv[2])
torch.set_num_threads(threads)
docking = DockingConfig()
geometry = Geometry(docking.geometry)
mean, scale = observation_normalization(geometry, u_scale=0.05)
agent = DoubleDQN(DQNConfig(), docking.action_array, mean, scale)
buffer = ReplayBuffer(100_000, 12, seed=0)
rng = np.random.default_rng(0)
obs = (mean + scale * rng.normal(size=(100_000, 12))).astype(np.float32)
buffer.add(obs, rng.integers(0, agent.n_actions, 100_000), -20 * rng.random(100_000),
           obs + 0.01 * scale, rng.random(100_000) < 0.01, np.zeros(100_000, dtype=np.int8))
mirror = mirror_permutation(docking.action_array, geometry)
for _ in range(20):
    agent.update(buffer.sample(512, mirror))
t0, c0 = time.perf_counter(), time.process_time()
for _ in range(n_updates):
    agent.update(buffer.sample(512, mirror))
print(n_updates / (time.perf_counter() - t0), n_updates / (time.process_time() - c0))
"""


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, check=True, capture_output=True,
                          text=True).stdout.strip()  # fmt: skip


def _run(argv: list[str], tree: Path, may_fail: bool = False, scratch: Path | None = None) -> dict:
    """One process in `tree`: wall seconds, CPU seconds (user + system, with children), and
    the last line it printed, with the `scratch` directory written `<tmp>` (the record holds
    no machine path); a failure raises unless `may_fail` (then its code is kept)."""
    env = {**os.environ, "PYTHONPATH": str(tree), "MPLBACKEND": "Agg"}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(argv, cwd=tree, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0 and not may_fail:
        raise RuntimeError(f"{' '.join(argv)} in {tree} failed ({done.returncode}): "
                           f"{done.stderr[-2000:]}")  # fmt: skip
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    lines = done.stdout.strip().splitlines()
    last = lines[-1] if lines else ""
    if scratch is not None:
        last = last.replace(str(scratch), "<tmp>")
    return {"wall_s": wall, "cpu_s": cpu, "last_line": last,
            "returncode": done.returncode}


def _stages(args: argparse.Namespace, work: Path, data: dict[str, Path]) -> dict[str, list]:
    """Stage name → a function of the tree that gives the argv to run there."""
    return {
        "import": lambda tree: [PY, "-c", "import mowerlib"],
        "cli_help": lambda tree: [PY, "-m", "mowerlib.cli", "--help"],
        "dqn_updates": lambda tree: [PY, "-c", DQN_UPDATES, str(args.dqn_updates), "1"],
        "dqn_updates_2_threads": lambda tree: [PY, "-c", DQN_UPDATES, str(args.dqn_updates),
                                               "2"],  # fmt: skip
        "curriculum": lambda tree: [PY, "-m", "mowerlib.cli", "train", "--out",
                                    str(work / tree.name / "agent.pt"), "--phase-env-steps",
                                    str(args.phase_env_steps), "--quiet"],  # fmt: skip
        "curriculum_full": lambda tree: [PY, "-m", "mowerlib.cli", "train", "--out",
                                         str(work / tree.name / "agent-full.pt"),
                                         "--quiet"],  # fmt: skip
        **{f"detector_{style}": (lambda tree, style=style: [
            PY, "-m", "mowerlib.cli", "detector", "train", "--data", str(data[style]),
            "--out", str(work / tree.name / f"detector-{style}.pt"), "--quiet"])
           for style in ("sim", "field")},  # fmt: skip
        "test_collection": lambda tree: [PY, "-m", "pytest", "--collect-only", "-q",
                                         "-p", "no:cacheprovider", "tests"],  # fmt: skip
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--base", default="740e3d5", help="git revision to compare against")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--dqn-updates", type=int, default=2000)
    p.add_argument("--phase-env-steps", type=int, default=250_000)
    p.add_argument("--detector-images", type=int, default=600)
    p.add_argument("--only", nargs="*", default=None, help="run only these stages")
    p.add_argument("--json", required=True)
    p.add_argument("--merge", action="store_true",
                   help="keep the stages of an existing --json that this run does not time")
    args = p.parse_args()
    if args.rounds < 1:
        p.error(f"--rounds must be at least 1, got {args.rounds}")
    base_sha, head_sha = _git("rev-parse", args.base), _git("rev-parse", "HEAD")
    dirty = bool(_git("status", "--porcelain", "--untracked-files=no"))
    rounds: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="pipeline-speed-") as tmp:
        work = Path(tmp)
        base_tree = work / "base"
        _git("worktree", "add", "--detach", str(base_tree), base_sha)
        trees = {"base": base_tree, "head": ROOT}
        try:
            data = {}
            for style in ("sim", "field"):  # the same images for both revisions
                data[style] = work / f"{style}-{args.detector_images}"
                _run([PY, "-m", "mowerlib.cli", "dataset", "--style", style, "--n",
                      str(args.detector_images), "--out", str(data[style]), "--seed", "11",
                      "--quiet"], base_tree)  # fmt: skip
            for name in trees:
                (work / trees[name].name).mkdir(exist_ok=True)
            stages = _stages(args, work, data)
            chosen = args.only or list(stages)
            unknown = set(chosen) - set(stages)
            if unknown:
                p.error(f"unknown stages {sorted(unknown)}; known: {list(stages)}")
            for i in range(args.rounds):
                order = ["base", "head"] if i % 2 == 0 else ["head", "base"]
                record: dict = {"load_average_1min_before": os.getloadavg()[0]}
                for stage in chosen:
                    record[stage] = {}
                    for name in order:
                        record[stage][name] = _run(stages[stage](trees[name]), trees[name],
                                                   may_fail=stage == "test_collection",
                                                   scratch=work)  # fmt: skip
                    print(f"round {i + 1}/{args.rounds} {stage}: base "
                          f"{record[stage]['base']['wall_s']:.2f} s, head "
                          f"{record[stage]['head']['wall_s']:.2f} s", flush=True)  # fmt: skip
                record["load_average_1min_after"] = os.getloadavg()[0]
                rounds.append(record)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base_tree)], cwd=ROOT,
                           check=False, capture_output=True)  # fmt: skip
    summary = {}
    for stage in chosen:
        entry = {}
        for name in ("base", "head"):
            entry[name] = {k: statistics.median(r[stage][name][k] for r in rounds)
                           for k in ("wall_s", "cpu_s")}  # fmt: skip
        entry["base_over_head_wall"] = entry["base"]["wall_s"] / entry["head"]["wall_s"]
        entry["base_over_head_cpu"] = entry["base"]["cpu_s"] / entry["head"]["cpu_s"]
        entry["per_round_base_over_head_wall"] = [
            r[stage]["base"]["wall_s"] / r[stage]["head"]["wall_s"] for r in rounds]
        if stage.startswith("dqn_updates"):  # by the wall clock, and by the process's CPU clock
            for i, key in enumerate(("updates_per_s", "updates_per_cpu_s")):
                entry[key] = {name: statistics.median(
                    float(r[stage][name]["last_line"].split()[i]) for r in rounds)
                    for name in ("base", "head")}  # fmt: skip
        summary[stage] = entry
    command = " ".join(["python", *[a if not a.startswith("/") else Path(a).name
                                    for a in sys.argv]])  # fmt: skip
    for entry in summary.values():
        entry["command"] = command
    if args.merge and Path(args.json).exists():
        import json

        old = json.loads(Path(args.json).read_text())
        summary = {**{k: v for k, v in old["stages"].items() if k not in summary}, **summary}
        rounds = [*old.get("every_round", []), *rounds]
    write_json_atomic(args.json, {
        "command": command,
        "base": base_sha, "head": head_sha, "head_has_uncommitted_changes": dirty,
        "rounds": args.rounds, "dqn_updates": args.dqn_updates,
        "phase_env_steps": args.phase_env_steps, "detector_images": args.detector_images,
        "timing": "median over rounds of each stage's own process; ratio = base / head; each "
                  "stage names the command of the run that timed it",
        "cpus": os.cpu_count(), "stages": summary, "every_round": rounds,
    })  # fmt: skip
    for stage, entry in summary.items():
        print(f"{stage:>16}: base {entry['base']['wall_s']:8.2f} s  head "
              f"{entry['head']['wall_s']:8.2f} s  base/head {entry['base_over_head_wall']:.2f} "
              f"(CPU {entry['base_over_head_cpu']:.2f})")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
