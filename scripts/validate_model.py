"""Shim: the logic lives in :mod:`ridegym.validation`."""
from ridegym.validation import main

raise SystemExit(main())
