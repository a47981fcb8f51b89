"""When the final curriculum phase may stop: a patience rule on its validations (issue 25).

The final phase trains to its whole budget (6M env steps, 60 % of a curriculum's time) and
`select_snapshot` keeps the best of its greedy snapshots, each validated on the trainer's own
fixed random starts (`GreedyValidation`: 1,024 starts from the training box, seeded by the
agent seed; never the paper90 grid, never the MuJoCo world). The patience rule
(`mowerlib.agent.validation.patience_stop`) ends the phase once the snapshot kept among those
validated so far has not changed over the last P validations (P × 64k env steps). Stopping
there changes no weights before the stop, so an agent stopped by the rule is the very agent
the whole budget makes whenever no later snapshot would have won.

This script trains each agent seed once with the curriculum's defaults (the whole budget),
keeps every snapshot's validation figures, and replays the rule on them for each candidate P.

The rule, written before any run of this study (2026-12-24, with the script):
`CurriculumConfig.final_phase_patience` becomes the smallest P of `PATIENCES` under which
every one of agent seeds 0–4 keeps the same snapshot as its whole budget (the same weights:
no figure of the multi-seed sweep changes); if no P of the list holds for all five, the
final phase keeps its whole budget (None). Seeds 5–9 are trained with the same defaults as a
check, reported and not judged: for the chosen P, how many of them keep the whole budget's
snapshot, and for each that does not, the validation figures of the snapshot kept against
the whole budget's.

    nice -n 10 .venv/bin/python benchmarks/tuning/final_phase_stop.py \\
        --seeds 0 1 2 3 4 --check-seeds 5 6 7 8 9 --workers 2 \\
        --out results/tuning/final_phase_stop.json

Each training is one process (one torch thread), `--workers` at a time, under the
reproduction's floating-point pins (`mowerlib.reproduction.FLOATING_POINT_PINS`, which
make the committed agents on any x86-64 machine); the record is
written after every training, and a seed already in it is not trained again (a cut-short
study resumes). A training's agent tensors are compared with the committed multi-seed agent
of its seed (`results/multiseed/points/seed=<s>-*/agent/agent.pt`), where there is one.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import hashlib
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PATIENCES = (5, 10, 15, 20, 25, 30, 40)
JUDGED_SEEDS = (0, 1, 2, 3, 4)
VALIDATION_ENV_STEPS = 250 * 256  # CurriculumConfig.validation_every × num_envs


def _tensor_digest(state: dict) -> str:
    """sha256 over a state dict's tensors (name order), their bytes only."""
    digest = hashlib.sha256()
    for name in sorted(state):
        digest.update(name.encode())
        digest.update(state[name].detach().contiguous().numpy().tobytes())
    return digest.hexdigest()


def train_seed(seed: int) -> dict:
    """One default curriculum of `seed` to its whole budget: every snapshot's figures, the
    kept one, and whether its tensors equal the committed multi-seed agent's."""
    from mowerlib.agent import CurriculumConfig, Policy
    from mowerlib.agent.curriculum import train_curriculum
    from mowerlib.agent.validation import select_snapshot

    t0 = time.perf_counter()
    result = train_curriculum(CurriculumConfig.for_run(seed=seed), progress=False)
    wall = time.perf_counter() - t0
    figures = [dict(f) for f, _ in result.snapshots]
    kept = select_snapshot(figures)
    digest = _tensor_digest(result.snapshots[kept][1])
    committed = sorted(ROOT.glob(f"results/multiseed/points/seed={seed}-*/agent/agent.pt"))
    same = None
    if committed:
        state = Policy.load(committed[0]).network.state_dict()
        same = _tensor_digest(state) == digest
    final = result.phases[-1]
    return {
        "seed": seed, "wall_s": wall, "env_steps": result.env_steps, "updates": result.updates,
        "final_phase": {"env_steps": final.env_steps, "wall_s": final.wall_s,
                        "updates": final.updates},
        "phase_wall_s": [p.wall_s for p in result.phases],
        "validations": len(figures), "kept": kept, "kept_tensor_sha256": digest,
        "same_as_committed_multiseed_agent": same, "snapshots": figures,
    }  # fmt: skip


def replay(row: dict, patience: int) -> dict:
    """The rule with `patience` replayed on one seed's snapshots."""
    from mowerlib.agent.validation import patience_stop, select_snapshot

    figures = row["snapshots"]
    n = patience_stop(figures, patience)
    ran = len(figures) if n is None else n
    kept = select_snapshot(figures[:ran])
    steps_saved = (len(figures) - ran) * VALIDATION_ENV_STEPS
    budget_share = row["final_phase"]["wall_s"] / max(1, row["final_phase"]["env_steps"])
    out = {
        "stops_after_validations": n,
        "kept": kept,
        "same_snapshot": kept == row["kept"],
        "final_phase_env_steps_saved": steps_saved,
        "final_phase_seconds_saved_estimate": steps_saved * budget_share,
    }
    if kept != row["kept"]:
        keys = ("success_rate", "precise_rate_all", "mae_x_cm", "mae_theta_deg", "offsets")
        out["kept_figures"] = {k: figures[kept][k] for k in keys}
        out["budget_figures"] = {k: figures[row["kept"]][k] for k in keys}
    return out


def decide(rows: dict[int, dict]) -> dict:
    """The rule (module doc) on the record's rows."""
    missing = [s for s in JUDGED_SEEDS if s not in rows]
    if missing:
        return {"patience": None, "complete": False, "missing_seeds": missing}
    table = {p: {s: replay(rows[s], p) for s in sorted(rows)} for p in PATIENCES}
    holds = [p for p in PATIENCES if all(table[p][s]["same_snapshot"] for s in JUDGED_SEEDS)]
    chosen = holds[0] if holds else None
    verdict = {"patience": chosen, "complete": True,
               "patiences_holding_for_judged_seeds": holds}  # fmt: skip
    checks = [s for s in rows if s not in JUDGED_SEEDS]
    if chosen is not None and checks:
        verdict["check_seeds_same_snapshot"] = sum(table[chosen][s]["same_snapshot"]
                                                   for s in checks)  # fmt: skip
        verdict["check_seeds"] = len(checks)
    if chosen is not None:
        saved = [table[chosen][s]["final_phase_seconds_saved_estimate"] for s in rows]
        verdict["mean_final_phase_seconds_saved_estimate"] = sum(saved) / len(saved)
    return {
        "verdict": verdict,
        "replays": {str(p): {str(s): r for s, r in t.items()} for p, t in table.items()},
    }


def main() -> int:
    sys.path.insert(0, str(ROOT))
    import json
    import multiprocessing

    from mowerlib.reproduction import pin_floating_point
    from mowerlib.results import write_json_atomic

    pins = pin_floating_point()  # the reproduction's floating-point path: its agents

    def read_json(path: Path) -> dict:
        return json.loads(Path(path).read_text())

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=list(JUDGED_SEEDS))
    parser.add_argument("--check-seeds", type=int, nargs="*", default=[5, 6, 7, 8, 9])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "results/tuning/final_phase_stop.json")
    args = parser.parse_args()
    record = read_json(args.out) if args.out.exists() else {}
    rows = {int(s): r for s, r in record.get("trainings", {}).items()}
    todo = [s for s in [*args.seeds, *args.check_seeds] if s not in rows]
    print(f"{len(rows)} seeds in the record, {len(todo)} to train: {todo}", flush=True)

    def write() -> None:
        out = {"study": "final_phase_stop", "rule": __doc__.split("The rule, ")[1].split(
               "\n\n")[0], "patiences": list(PATIENCES),
               "protocol": "random_trainer_validation",
               "seeds": "each agent seed s: GreedyValidation seed [s, 5]",
               "judged_seeds": list(JUDGED_SEEDS),
               "command": "python benchmarks/tuning/final_phase_stop.py " + " ".join(
                   sys.argv[1:]),
               "floating_point_pins": pins,
               "trainings": {str(s): rows[s] for s in sorted(rows)}, **decide(rows)}  # fmt: skip
        write_json_atomic(args.out, out)

    spawn = multiprocessing.get_context("spawn")  # each worker imports torch under the pins
    with concurrent.futures.ProcessPoolExecutor(args.workers, mp_context=spawn) as pool:
        futures = {pool.submit(train_seed, s): s for s in todo}
        for future in concurrent.futures.as_completed(futures):
            row = future.result()
            rows[row["seed"]] = row
            print(
                f"seed {row['seed']}: {row['wall_s']:.0f} s, {row['validations']} validations,"
                f" kept #{row['kept']}, same as committed: "
                f"{row['same_as_committed_multiseed_agent']}",
                flush=True,
            )
            write()
    write()
    verdict = read_json(args.out).get("verdict", {})
    print("verdict:", verdict)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
