# The robustness sweep of notebook 03 as a grid: each reality factor of
# mowerlib.robustness.FACTORS scaled from zero (the others at the default level), for the
# DDQN agent and the P-controller, 50 random starts each in the closed loop with perfect
# readings. tests/test_sweep.py checks these cases are FACTORS' levels.
#   mowerlib sweep sweeps/robustness.yaml --out results/sweeps/robustness [--address HOST:PORT]
name: robustness
stages: [evaluate]
grid:
  controller: [ddqn, p-controller]
  cases:
    - {factor: reading noise, level: 0}
    - {factor: reading noise, level: 0.5}
    - {factor: reading noise, level: 1}
    - {factor: reading noise, level: 2}
    - {factor: reading noise, level: 4}
    - {factor: dropped detections, level: 0}
    - {factor: dropped detections, level: 0.1}
    - {factor: dropped detections, level: 0.2}
    - {factor: dropped detections, level: 0.4}
    - {factor: latency, level: 0}
    - {factor: latency, level: 1}
    - {factor: latency, level: 2}
    - {factor: latency, level: 3}
    - {factor: slip, level: 0}
    - {factor: slip, level: 0.05}
    - {factor: slip, level: 0.1}
    - {factor: slip, level: 0.2}
    - {factor: slip, level: 0.4}
    - {factor: camera mounting, level: 0}
    - {factor: camera mounting, level: 1}
    - {factor: camera mounting, level: 2}
    - {factor: camera mounting, level: 4}
    - {factor: camera mounting, level: 8}
params:
  evaluate: {agent: results/agent.pt, protocol: random, n: 50, reality: default, loop: true}
max_retries: 2
aggregate: robustness
