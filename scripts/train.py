"""Train a PPO damping policy (the same as ``ridegym train``; see :mod:`ridegym.agents.train_cli`).

    python scripts/train.py --seed 0 --damper-delay-s 0.003
"""

from __future__ import annotations

import sys

from ridegym.agents.train_cli import main

if __name__ == "__main__":
    sys.exit(main())
