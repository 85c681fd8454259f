"""The lab (``ridegym.agents``; the repository's ``agents/`` folder): what runs on top of the library.

The benchmark (the main job) and its report, PPO training and tuning, distillation of the MPC
teacher, the MPC bounds, importing SB3 / RL Zoo runs, and the studies: validation against the
thesis, the thesis's reproduction, the ablation, calibration, delay stability, table
generation and the passive optimisation. Its data: ``policies/`` (the shipped policy folders),
``gains/`` (the laws' tuned gains and the passive optima), ``hyperparams/`` (PPO's, as RL Zoo
reads them). Nothing in the library below (:mod:`ridegym.core`, :mod:`ridegym.physics`,
:mod:`ridegym.envs`, :mod:`ridegym.controllers`) imports it.
"""
