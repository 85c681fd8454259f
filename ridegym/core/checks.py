"""The one test of "a number" every validator of the package applies to its inputs.

A setting, a parameter, a scenario field, a damping bound or an action that should be a number
must be a real number: a Python or numpy integer or float. A bool is refused (``True`` is not
1 m/s), and so are a string (``"20"`` is not converted), a complex number and an integer too large
for a float (``10**400``); :func:`is_number` also asks for a finite value.
"""

from __future__ import annotations

import math
from typing import Any, TypeAlias, TypeGuard, TypeVar, overload

import numpy as np

__all__ = ["REAL_TYPES", "is_real", "is_number", "is_integer", "python_number"]

REAL_TYPES = (int, float, np.integer, np.floating)

#: what :func:`is_real` accepts
Real: TypeAlias = int | float | np.integer[Any] | np.floating[Any]

_T = TypeVar("_T")


def is_real(x: object) -> TypeGuard[Real]:
    """A real number (numpy scalars included; booleans, strings and complex numbers not), finite or not."""
    return isinstance(x, REAL_TYPES) and not isinstance(x, (bool, np.bool_))


def is_number(x: object) -> TypeGuard[Real]:
    """A finite real number (numpy scalars included, booleans not; an integer beyond the float range not)."""
    if not is_real(x):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:  # an int too large for a float
        return False


def is_integer(x: object) -> bool:
    """A Python or numpy integer, not a bool."""
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


@overload
def python_number(x: np.integer[Any]) -> int: ...
@overload
def python_number(x: np.floating[Any]) -> float: ...
@overload
def python_number(x: _T) -> _T: ...
def python_number(x: object) -> object:
    """A numpy scalar as the Python int or float of exactly its value (anything else as given), so
    that arithmetic on it runs in float64 like that on any other number."""
    return x.item() if isinstance(x, np.generic) else x
