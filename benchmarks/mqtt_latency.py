"""MQTT link benchmark on loopback: publish → mower latency and the 5 Hz schedule's jitter.

A private Mosquitto (the secured config of `MosquittoBroker`, info-level log), a realtime
mower node in this process, and the controller in a subprocess
(`python -m mowerlib.mqtt.controller`, the same client and drift-free `Ticker` that
`mowerlib dock` uses) sending at 5 Hz for `--seconds` (60 by default), then at `--burst-hz`
for `--burst-n` more commands (more latency samples, same path).

- latency: the node's apply time (after validation, so an upper bound on receive time) −
  the controller's wall clock just before `publish`; same machine, same clock.
- schedule jitter: the controller's publish time − the tick's deadline (monotonic clock),
  and the mower-side arrival interval − 0.2 s.

Targets (issue 6): latency p99 ≤ 10 ms, jitter p99 ≤ 5 ms.

    .venv/bin/python benchmarks/mqtt_latency.py --json results/benchmarks/mqtt.json
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from mowerlib.mqtt import MosquittoBroker, MowerNode, MowerNodeConfig
from mowerlib.reality import REALITY_PRESETS
from mowerlib.results import write_json_atomic

LATENCY_TARGET_MS = 10.0
JITTER_TARGET_MS = 5.0


def percentiles(values_ms: np.ndarray) -> dict:
    values_ms = np.asarray(values_ms, dtype=float)
    return {
        "n": int(values_ms.size),
        "p50_ms": float(np.percentile(values_ms, 50)),
        "p99_ms": float(np.percentile(values_ms, 99)),
        "max_ms": float(values_ms.max()),
        "mean_ms": float(values_ms.mean()),
    }


def run_phase(broker, mower_id: str, seconds: float, rate_hz: float) -> dict:
    node = MowerNode(broker.endpoint("mower", mower_id),
                     MowerNodeConfig(mower_id=mower_id, mode="realtime",
                                     reality=REALITY_PRESETS["ideal"])).start()  # fmt: skip
    env = {**os.environ, "MOWERLIB_MQTT_PASSWORD": broker.password("controller", mower_id)}
    with tempfile.TemporaryDirectory() as tmp:
        tick_log = Path(tmp) / "ticks.txt"
        cmd = [sys.executable, "-m", "mowerlib.mqtt.controller", "--broker", broker.address,
               "--id", mower_id, "--v", "0.05", "--duration", str(seconds),
               "--tick-log", str(tick_log)]  # fmt: skip
        if rate_hz != 5.0:
            cmd += ["--rate", str(rate_hz)]
        run = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=seconds + 60)
        if run.returncode != 0:
            raise RuntimeError(f"controller failed:\n{run.stdout}\n{run.stderr}")
        ticks = np.loadtxt(tick_log, ndmin=2)  # seq, deadline, publish mono, publish wall
    time.sleep(0.3)
    node.close()
    applied = {e.seq: e.wall_time for e in node.history("apply") if e.v > 0}
    seqs = ticks[:, 0].astype(int)
    got = np.array([s in applied for s in seqs])
    latency_ms = np.array([applied[s] for s in seqs[got]]) - ticks[got, 3]
    arrivals = np.array(sorted(applied.values()))
    out = {
        "rate_hz": rate_hz,
        "seconds": seconds,
        "commands_sent": int(len(seqs)),
        "commands_applied": int(got.sum()),
        "rejected": dict(node.rejected),
        "latency": percentiles(latency_ms * 1e3),
        "schedule_jitter": percentiles(np.abs(ticks[:, 2] - ticks[:, 1]) * 1e3),
    }
    if len(arrivals) > 2:
        out["arrival_interval_jitter"] = percentiles(np.abs(np.diff(arrivals) - 1 / rate_hz) * 1e3)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="length of the 5 Hz run")
    parser.add_argument("--burst-n", type=int, default=2000, help="extra latency samples")
    parser.add_argument("--burst-hz", type=float, default=100.0)
    parser.add_argument("--json", default="results/benchmarks/mqtt.json")
    args = parser.parse_args()
    t0 = time.perf_counter()
    with MosquittoBroker(debug_log=False) as broker:
        five_hz = run_phase(broker, "bench5hz", args.seconds, 5.0)
        burst = (run_phase(broker, "benchburst", args.burst_n / args.burst_hz, args.burst_hz)
                 if args.burst_n > 0 else None)  # fmt: skip
        version = broker.log_text().split("mosquitto version ")[1].split()[0]
    results = {
        "what": "MQTT link on loopback: controller subprocess → Mosquitto → realtime mower node",
        "command": "python benchmarks/mqtt_latency.py " + " ".join(sys.argv[1:]),
        "mosquitto": version,
        "python": platform.python_version(),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs (shared with other jobs)",
        "targets": {"latency_p99_ms": LATENCY_TARGET_MS, "jitter_p99_ms": JITTER_TARGET_MS},
        "five_hz": five_hz,
        "burst": burst,
        "wall_clock_s": time.perf_counter() - t0,
    }
    lat = five_hz["latency"]
    jit = five_hz["schedule_jitter"]
    results["meets_targets"] = bool(lat["p99_ms"] <= LATENCY_TARGET_MS
                                    and jit["p99_ms"] <= JITTER_TARGET_MS)  # fmt: skip
    write_json_atomic(args.json, results)
    print(
        f"5 Hz for {args.seconds:.0f} s: {five_hz['commands_applied']}/"
        f"{five_hz['commands_sent']} applied; latency p50 {lat['p50_ms']:.2f} ms, "
        f"p99 {lat['p99_ms']:.2f} ms; schedule jitter p99 {jit['p99_ms']:.2f} ms; "
        f"arrival jitter p99 {five_hz['arrival_interval_jitter']['p99_ms']:.2f} ms"
    )
    if burst:
        print(
            f"{args.burst_hz:.0f} Hz burst: latency p50 {burst['latency']['p50_ms']:.2f} ms, "
            f"p99 {burst['latency']['p99_ms']:.2f} ms over {burst['latency']['n']} commands"
        )
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
