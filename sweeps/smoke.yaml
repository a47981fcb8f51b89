# A tiny grid that finishes in a few minutes on a 2-core machine: two seeds, each a short
# curriculum (a few thousand env steps per phase) and 4 random starts with perfect readings.
#   mowerlib sweep sweeps/smoke.yaml --out results/sweeps/smoke
name: smoke
stages: [agent, evaluate]
grid:
  seed: [0, 1]
params:
  agent: {phase_env_steps: 4096, num_envs: 64}
  evaluate: {protocol: random, n: 4, reality: ideal}
max_retries: 1
aggregate: table1
