"""The episode return ranks fixed dampings as the thesis's grip index does.

Each fixed (passive) damping is held as a constant action ``damping_to_action(damping)`` for a
whole episode of one scenario; the Spearman rank correlation between the return and the grip
index the objective stands for must be at least 0.95.
"""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from scipy.stats import spearmanr

import ridegym
from ridegym import damping_to_action

MIN_RHO = 0.95

# all four coefficients scaled together over 0.3-20 N s/mm, plus asymmetric sets [N s/mm]
SYMMETRIC = [np.full(4, s) for s in np.geomspace(0.3, 20.0, 9)]
ASYMMETRIC = [np.array(d, dtype=float) for d in (
    (2.5, 3.0, 2.5, 3.0),  # thesis base
    (1.0, 4.0, 1.0, 4.0),  # soft compression, firm rebound
    (4.0, 1.0, 4.0, 1.0),  # the reverse
    (0.5, 10.0, 2.0, 3.0),
    (10.0, 0.5, 3.0, 2.0),
    (2.0, 3.0, 8.0, 12.0),  # soft front, firm rear
    (8.0, 12.0, 1.0, 1.5),  # firm front, soft rear
)]
DAMPINGS_N_S_PER_M = [d * 1000.0 for d in SYMMETRIC + ASYMMETRIC]

INDEX = {"average": "average_grip_index", "front": "front_grip_index", "rear": "rear_grip_index"}


def episode(scenario, damping, objective):
    env = gymnasium.make(ridegym.ENV_ID, scenario=scenario, objective=objective)
    env.reset(seed=0)
    a = damping_to_action(damping)
    ret, done = 0.0, False
    while not done:
        _, r, terminated, truncated, info = env.step(a)
        ret += r
        done = terminated or truncated
    assert truncated and not terminated, info["failure"]
    return ret, info["episode_metrics"]


@pytest.mark.parametrize("objective", ["average", "front", "rear"])
@pytest.mark.parametrize("scenario", ["random_road", "braking"])
def test_return_ranks_dampings_like_grip_index(scenario, objective):
    returns, grips = [], []
    for d in DAMPINGS_N_S_PER_M:
        ret, m = episode(scenario, d, objective)
        returns.append(ret)
        grips.append(m[INDEX[objective]])
    rho = spearmanr(returns, grips).statistic
    order = np.argsort(returns)
    detail = "\n".join(
        f"  {np.round(DAMPINGS_N_S_PER_M[i] / 1000, 2)} N s/mm: return {returns[i]:9.3f}  "
        f"{INDEX[objective]} {grips[i]:.4f}"
        for i in order
    )
    print(f"{scenario} objective={objective}: Spearman rho = {rho:.4f}")
    assert rho >= MIN_RHO, f"Spearman rho {rho:.4f} < {MIN_RHO} ({scenario}, {objective}); by return:\n{detail}"
    # the grip spread is real: the dampings are not all alike
    assert max(grips) / min(grips) > 1.3
