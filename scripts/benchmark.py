"""Shim: the benchmark lives in :mod:`agents.benchmark` (``ridegym benchmark``)."""
from agents.benchmark import main

raise SystemExit(main())
