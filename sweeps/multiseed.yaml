# The whole pipeline over five seeds: a field-style dataset and detector, the four-phase
# curriculum, the agent on the 90 trials with perfect readings in the training env (notebook
# 02's check), and the 90 trials through the vision loop under the default reality model
# (each seed also draws its own camera mounting error; notebook 03's Table I). Its aggregate
# is Table I over seeds with 95 % bootstrap intervals and the success rate with a Wilson
# interval (`perfect` the same for perfect readings). `mowerlib reproduce --check` takes
# its tolerance bands from this spread.
#   mowerlib sweep sweeps/multiseed.yaml --out results/multiseed [--address HOST:PORT]
name: multiseed
stages: [detector, agent, perfect, evaluate]
grid:
  seed: [0, 1, 2, 3, 4]
params:
  detector: {style: field, n: 3000, epochs: 24}
  agent: {}
  perfect: {protocol: paper90}
  evaluate: {protocol: paper90, reality: default, style: field}
resources: {detector: 1, agent: 1, perfect: 1, evaluate: 1}
max_retries: 2
aggregate: table1
