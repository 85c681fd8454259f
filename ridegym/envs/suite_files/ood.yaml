# Scenarios outside the training distribution (format: ridegym/envs/suites.py): other speeds, road
# classes, brake programmes, steps and durations than `"training"` draws (speeds 10-40 m/s,
# classes A-C, trapezoidal brakes to 14 bar, 5 s). Road seeds 11-29 are not benchmark roads.
# The ablation (agents/ablation.py) also runs this suite on other bikes (VehicleParams presets).
description: out-of-distribution scenarios for the learned controllers
families:
  speed_low:                  # 8 m/s (training: >= 10)
    - {scenario: slow_b11, speed_mps: 8.0, road_class: B, road_seed: 11}
    - {scenario: slow_b12, speed_mps: 8.0, road_class: B, road_seed: 12}
    - {scenario: slow_b13, speed_mps: 6.0, road_class: B, road_seed: 13}
  speed_high:                 # 50-55 m/s (training: <= 40)
    - {scenario: fast_b11, speed_mps: 50.0, road_class: B, road_seed: 11}
    - {scenario: fast_b12, speed_mps: 50.0, road_class: B, road_seed: 12}
    - {scenario: fast_a13, speed_mps: 55.0, road_class: A, road_seed: 13}
  road_class_d:               # a rough road (training: A-C)
    - {scenario: rough_d14, speed_mps: 15.0, road_class: D, road_seed: 14}
    - {scenario: rough_d15, speed_mps: 12.0, road_class: D, road_seed: 15}
    - {scenario: rough_d16, speed_mps: 20.0, road_class: D, road_seed: 16}
  brake_programmes:           # pulsed, panic, slow-onset and two-phase brakes (training: one trapezoid)
    - scenario: pulsed_4hz
      speed_mps: 25.0
      road_class: B
      road_seed: 21
      brake_points: [[0.5, 0.0], [0.62, 12.0], [0.75, 4.0], [0.87, 12.0], [1.0, 4.0], [1.12, 12.0], [1.25, 4.0], [1.37, 12.0], [1.5, 4.0], [1.62, 12.0], [1.75, 0.0]]
    - scenario: panic_stop
      speed_mps: 30.0
      road_class: B
      road_seed: 22
      brake_points: [[0.5, 0.0], [0.65, 16.0], [3.5, 16.0], [3.8, 0.0]]
      speed_points: [[0.0, 30.0], [0.6, 30.0], [3.6, 11.0], [5.0, 11.0]]
    - scenario: slow_onset
      speed_mps: 25.0
      road_class: B
      road_seed: 23
      brake_points: [[0.3, 0.0], [3.3, 8.0], [4.0, 8.0], [4.8, 0.0]]
    - scenario: two_phase
      speed_mps: 25.0
      road_class: C
      road_seed: 24
      brake_points: [[0.3, 0.0], [0.6, 6.0], [1.4, 6.0], [1.7, 0.0], [2.3, 0.0], [2.5, 12.0], [3.5, 12.0], [4.0, 0.0]]
      bank_points: [[0.0, 0.0], [2.0, 0.0], [3.0, 35.0], [5.0, 35.0]]
  step_fast:                  # a 6 cm step met at 35 m/s, and a 4 cm drop
    - {scenario: step_up_35, speed_mps: 35.0, step_height_m: 0.06, step_rise_time_s: 0.03, step_time_s: 1.0}
    - {scenario: step_down_20, speed_mps: 20.0, step_height_m: -0.04, step_rise_time_s: 0.05, step_time_s: 1.0}
  long_ride:                  # 15 s (training: 5 s)
    - scenario: long_b25
      duration_s: 15.0
      speed_mps: 22.0
      road_class: B
      road_seed: 25
      brake_points: [[2.0, 0.0], [2.8, 10.0], [4.0, 10.0], [5.0, 0.0], [10.0, 0.0], [10.5, 6.0], [12.0, 6.0], [12.5, 0.0]]
      bank_points: [[0.0, 0.0], [5.0, 0.0], [6.0, 40.0], [9.0, 40.0], [10.0, 0.0]]
    - {scenario: long_c26, duration_s: 15.0, speed_mps: 18.0, road_class: C, road_seed: 26}
