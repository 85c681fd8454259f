"""Shim: the logic lives in :mod:`agents.optimise_cli`."""
from agents.optimise_cli import main

raise SystemExit(main())
