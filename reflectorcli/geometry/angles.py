"""Angles: the one wrapping rule of the package.

>>> import math
>>> round(wrap_angle(3 * math.pi / 2), 12) == round(-math.pi / 2, 12)
True
"""

from __future__ import annotations

import math
from typing import Any, TypeVar, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["TWO_PI", "wrap_angle", "wrap_angles"]

TWO_PI = 2.0 * math.pi

A = TypeVar("A", float, np.ndarray)


@overload
def wrap_angle(a: float) -> float: ...
@overload
def wrap_angle(a: NDArray[Any]) -> NDArray[np.float64]: ...
def wrap_angle(a: float | NDArray[Any]) -> float | NDArray[np.float64]:
    """``a`` wrapped to ``[-pi, pi)``; a float or a numpy array, elementwise (the same arithmetic
    for both, so scalar and vectorised code agree to the bit)."""
    out: float | NDArray[np.float64] = (a + math.pi) % TWO_PI - math.pi
    return out


def wrap_angles(a: ArrayLike) -> NDArray[np.float64]:
    """:func:`wrap_angle` on anything array-like (a list, a scalar, an array), as a float array.

    >>> wrap_angles([0.0, 4.0]).round(6).tolist()
    [0.0, -2.283185]
    """
    out: NDArray[np.float64] = wrap_angle(np.asarray(a, dtype=np.float64))
    return out
