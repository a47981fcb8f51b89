# The curriculum with the reality model's actuation in the training env (latency, gain error,
# noise, deadband: `mowerlib train --train-reality default`), five seeds. Compared with the
# paper-simulator agents of sweeps/multiseed.yaml on random validation starts by
# benchmarks/tuning/agents.py (results/tuning/train_reality.json).
#   mowerlib sweep sweeps/train_reality.yaml --out results/sweeps/train_reality
name: train_reality
stages: [agent]
grid:
  seed: [0, 1, 2, 3, 4]
params:
  agent: {train_reality: default}
resources: {agent: 1}
max_retries: 1
