"""Where the package's data folders are, in a source checkout and in an installed wheel.

The wheel installs one import package, ``ridegym``: the lab (the repository's ``agents/``
folder) as ``ridegym.agents`` and the thesis's tables (``lookup_tables/``) as
``ridegym.lookup_tables``, real folders inside ``ridegym/``. A checkout keeps them beside
``ridegym/`` (the top-level folders of the repository), and ``ridegym/__init__.py`` maps the two
import names onto them. Data that the library reads from the lab's folders (the tuned gains of
the laws and the passive optima, the shipped policies) is found through :data:`LAB_DIR`, without
importing the lab.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["LAB_DIR", "PACKAGE_DIR", "checkout_folder"]

PACKAGE_DIR = Path(__file__).resolve().parent.parent
"""The ``ridegym/`` package folder."""


def checkout_folder(name: str) -> Path:
    """``ridegym/<name>`` in an installed wheel, else the checkout's top-level ``<name>/``."""
    inside = PACKAGE_DIR / name
    return inside if inside.is_dir() else PACKAGE_DIR.parent / name


LAB_DIR = checkout_folder("agents")
"""The lab's folder (``ridegym.agents``): policies, gains, hyperparameters. (The tables' folder is
``ridegym.lookup_tables.TABLE_DIR``: a data package, imported by the controllers that read it.)"""
