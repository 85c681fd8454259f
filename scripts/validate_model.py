"""Shim: the logic lives in :mod:`ridegym.agents.validation`."""
from ridegym.agents.validation import main

raise SystemExit(main())
