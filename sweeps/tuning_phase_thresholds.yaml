# The curriculum's phase thresholds (CurriculumConfig.phase_thresholds, -260/-130/-150/None)
# were read off five seeds' training curves with no committed record (issue 11, item 3).
# Written 2026-12-15, before these runs: the variant trains every phase to its budget
# (2.5M/2.5M/2.5M/6M env steps, the run the thresholds were read from), on all five agent
# seeds the pipeline trains (the multi-seed sweep's 0-4). benchmarks/tuning/agents.py
# compares it with the multi-seed agents (the default family, re-measured in the same
# record through today's loop) on random starts from the validation seeds 11-13 x 100,
# perfect readings, default reality: results/tuning/phase_thresholds_five.json. The rule
# (benchmarks/tuning/RULES.md, agent settings): the variant replaces the thresholds when,
# through the default loop, its success rate is not lower and its MAE X and MAE θ are both
# lower (means over the five agents x validation seeds).
#   mowerlib sweep sweeps/tuning_phase_thresholds.yaml --out results/sweeps/tuning_phase_thresholds --num-cpus 2
name: tuning_phase_thresholds
stages: [agent]
grid:
  seed: [0, 1, 2, 3, 4]
  cases:
    - {variant: every-phase-to-budget, set: {phase_thresholds: [null, null, null, null]}}
resources: {agent: 1}
max_retries: 1
