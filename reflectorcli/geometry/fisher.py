"""Fisher information of range-bearing observations of point reflectors, and the CRLB it bounds.

For a reflector at offset ``(dx, dy)`` from the lidar, distance ``r``, the range measurement has
gradient ``(-dx/r, -dy/r, 0)`` with respect to the pose ``(x, y, heading)`` and the bearing
``(dy/r^2, -dx/r^2, -1)``; the Fisher information is
``F = sum(g_r g_r^T / sigma_r^2 + g_b g_b^T / sigma_b^2)``. The **position std** is
``sqrt(largest eigenvalue of the 2x2 position block of F^-1)``, the standard deviation along the
worst direction, computed through the Schur complement ``J = F_pp - f f^T / F_tt``: std
``= 1 / sqrt(smallest eigenvalue of J)``; infinite where the information is singular.

:func:`fisher_sums` gives the six distinct entries of ``F`` summed per group (vectorised, and
additive over chunks of observations); :func:`fisher_information` the 3x3 matrix of one pose by
explicit outer products (the independent form the tests and the brute-force oracle use).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["FisherSums", "fisher_sums", "std_from_fisher", "fisher_position_std", "position_std",
           "fisher_information"]

#: ``(fxx, fxy, fyy, fxt, fyt, ftt)`` per group
FisherSums = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                   NDArray[np.float64], NDArray[np.float64]]


def fisher_sums(dx: NDArray[np.float64], dy: NDArray[np.float64], group: NDArray[np.int64], n_groups: int,
                range_std: float, bearing_std: float) -> FisherSums:
    """Entries of ``F`` per group of (reflector - lidar) offsets ``dx``, ``dy`` (flat arrays)."""
    r2 = dx * dx + dy * dy
    ir2 = 1.0 / r2
    wr = ir2 / range_std**2  # range term: g_r g_r^T = (dx, dy)(dx, dy)^T / r^2
    wb = ir2 * ir2 / bearing_std**2  # bearing term: (dy, -dx)(dy, -dx)^T / r^4
    dxx, dyy, dxy = dx * dx, dy * dy, dx * dy
    fxx = np.bincount(group, dxx * wr + dyy * wb, n_groups)
    fyy = np.bincount(group, dyy * wr + dxx * wb, n_groups)
    fxy = np.bincount(group, dxy * (wr - wb), n_groups)
    wt = ir2 / bearing_std**2  # bearing x heading: (dy, -dx) / r^2 * (-1)
    fxt = np.bincount(group, -dy * wt, n_groups)
    fyt = np.bincount(group, dx * wt, n_groups)
    ftt = np.bincount(group, None, n_groups) / bearing_std**2
    return (_f64(fxx), _f64(fxy), _f64(fyy), _f64(fxt), _f64(fyt), _f64(ftt))


def _f64(a: Any) -> NDArray[np.float64]:
    """A weighted ``bincount`` as what it is, float64 (the stubs say intp; no copy is made)."""
    return np.asarray(a, dtype=np.float64)


def std_from_fisher(fxx: NDArray[Any], fxy: NDArray[Any], fyy: NDArray[Any], fxt: NDArray[Any],
                    fyt: NDArray[Any], ftt: NDArray[Any]) -> NDArray[np.float64]:
    """Worst-direction position std from the entries of ``F`` (Schur complement on the heading)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_t = np.where(ftt > 0, 1.0 / ftt, 0.0)
        a = fxx - fxt * fxt * inv_t
        b = fxy - fxt * fyt * inv_t
        c = fyy - fyt * fyt * inv_t
        half_tr = 0.5 * (a + c)
        lam_min = half_tr - np.sqrt(0.25 * (a - c) ** 2 + b * b)
        scale = np.maximum(np.abs(half_tr), 1e-300)
        std = np.where((lam_min > 1e-12 * scale) & (ftt > 0), 1.0 / np.sqrt(np.maximum(lam_min, 1e-300)), np.inf)
    return np.asarray(std, dtype=float)


def fisher_position_std(dx: NDArray[np.float64], dy: NDArray[np.float64], group: NDArray[np.int64],
                        n_groups: int, range_std: float, bearing_std: float) -> NDArray[np.float64]:
    """CRLB position std per group of (reflector - lidar) offsets; infinite where singular."""
    return std_from_fisher(*fisher_sums(dx, dy, group, n_groups, range_std, bearing_std))


def position_std(lidar_xy: Sequence[float], reflectors_xy: NDArray[np.float64], range_std: float,
                 bearing_std: float) -> float:
    """CRLB position std (metres) of a fix from one lidar position and the reflectors it sees.

    >>> round(position_std((0, 0), np.array([[2.0, 0.0], [0.0, 2.0]]), 0.01, 0.002), 9)
    0.01
    """
    rxy = np.asarray(reflectors_xy, dtype=float).reshape(-1, 2)
    if not len(rxy):
        return math.inf
    dx = rxy[:, 0] - float(lidar_xy[0])
    dy = rxy[:, 1] - float(lidar_xy[1])
    return float(fisher_position_std(dx, dy, np.zeros(len(rxy), dtype=np.int64), 1, range_std, bearing_std)[0])


def fisher_information(pose: ArrayLike, reflectors_xy: ArrayLike, range_std_m: float,
                       bearing_std_rad: float) -> NDArray[np.float64]:
    """Fisher information of ``(x, y, heading)`` from range+bearing to ``reflectors_xy`` at ``pose``.

    Its inverse is the Cramér-Rao bound of any unbiased fix with that measurement model.
    """
    p = np.asarray(pose, float)
    q = np.asarray(reflectors_xy, float).reshape(-1, 2)
    dx, dy = q[:, 0] - p[0], q[:, 1] - p[1]
    r2 = dx * dx + dy * dy
    r = np.sqrt(r2)
    jr = np.stack([-dx / r, -dy / r, np.zeros_like(r)], 1)
    jb = np.stack([dy / r2, -dx / r2, -np.ones_like(r)], 1)
    info: NDArray[np.float64] = jr.T @ jr / range_std_m**2 + jb.T @ jb / bearing_std_rad**2
    return info
