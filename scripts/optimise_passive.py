"""Shim: the logic lives in :mod:`ridegym.agents.optimise_cli`."""
from ridegym.agents.optimise_cli import main

raise SystemExit(main())
