# The benchmark's built-in suite (read by ridegym.agents.benchmark.benchmark_suite; format: ridegym/envs/suites.py).
# Families in report order; each lists its scenarios. --quick keeps the first and last of each family.
description: the thesis's studies and held-out random scenarios
families:
  step:                       # 0.1 m step, rise 0.20 s ... 0.04 s (thesis 4.6.4 / 4.8.1), 17
    - study: step_sweep
  random_roads:               # thesis roads 1-6 as ISO 8608 class B, seeds 1-6, 6
    - study: random_roads
  braking:                    # road 2, 0-14 bar (thesis 4.8.6), 15
    - study: braking_sweep
  banking:                    # road 2, 0-50 deg (thesis 4.8.8), 6
    - study: banking_sweep
  bank_brake:                 # road 2, bank 0-50 deg x brake 0-14 bar (App. B / D grid), 90
    - study: bank_brake_grid
  held_out:                   # random scenarios on road seeds never trained on, 32
    - held_out: 32
      seed: 8608
