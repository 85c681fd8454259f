"""Shim: the logic lives in :mod:`ridegym.agents.reproduction`."""
from ridegym.agents.reproduction import main

raise SystemExit(main())
