"""Shim: the benchmark lives in :mod:`ridegym.agents.benchmark` (``ridegym benchmark``)."""
from ridegym.agents.benchmark import main

raise SystemExit(main())
