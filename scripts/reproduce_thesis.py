"""Shim: the logic lives in :mod:`agents.reproduction`."""
from agents.reproduction import main

raise SystemExit(main())
