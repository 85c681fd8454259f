"""Regenerate the bank x brake lookup tables: a front to :func:`ridegym.agents.lookup_generation.main`.

    python scripts/make_lookup_table.py --help      # the same as `ridegym lookup --help`
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ridegym.agents.lookup_generation import main  # noqa: E402

if __name__ == "__main__":
    raise SystemExit(main())
