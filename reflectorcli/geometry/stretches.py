"""Stretches along a line: where rules 1-3 (range, field of view, full hit) hold for each
reflector as the lidar moves on ``L(t) = P0 + t u``, in closed form, and the set algebra of such
stretches (one interval sweep, :mod:`reflectorcli.geometry.sweep`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reflectorcli.geometry.shapes import CYLINDER, F, LidarRule, Reflectors, Vec
from reflectorcli.geometry.sweep import subtract_intervals

__all__ = ["T_TOL", "Stretches", "candidate_stretches", "subtract_stretches"]


#: interval ends found by bisection are this close (metres) to the true end
T_TOL = 1e-7


@dataclass(frozen=True, eq=False)
class Stretches:
    """Intervals ``[t0, t1]`` of the line parameter, per reflector (sorted by reflector, then t0)."""

    refl: NDArray[np.int64]
    t0: F
    t1: F

    def __len__(self) -> int:
        return len(self.refl)

    @classmethod
    def empty(cls) -> "Stretches":
        return cls(np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0))

    @classmethod
    def make(cls, refl: Any, t0: Any, t1: Any) -> "Stretches":
        refl = np.asarray(refl, dtype=np.int64).reshape(-1)
        t0 = np.asarray(t0, dtype=float).reshape(-1)
        t1 = np.asarray(t1, dtype=float).reshape(-1)
        ok = t1 > t0
        refl, t0, t1 = refl[ok], t0[ok], t1[ok]
        order = np.lexsort((t0, refl))
        return cls(refl[order], t0[order], t1[order])

    def of(self, j: int) -> list[tuple[float, float]]:
        k0, k1 = np.searchsorted(self.refl, [j, j + 1])
        return [(float(a), float(b)) for a, b in zip(self.t0[k0:k1], self.t1[k0:k1])]

    def length(self, n: int) -> F:
        """Total length per reflector ``0 .. n-1``."""
        return np.asarray(np.bincount(self.refl, self.t1 - self.t0, minlength=n), dtype=np.float64)

    def contains(self, j: Any, t: Any) -> NDArray[np.bool_]:
        """Whether ``t`` lies in a stretch of reflector ``j`` (elementwise over queries)."""
        j = np.asarray(j, dtype=np.int64).reshape(-1)
        t = np.asarray(t, dtype=float).reshape(-1)
        out = np.zeros(len(t), dtype=bool)
        k0 = np.searchsorted(self.refl, j, "left")
        k1 = np.searchsorted(self.refl, j, "right")
        for q in np.flatnonzero(k1 > k0):
            i = int(np.searchsorted(self.t0[k0[q]:k1[q]], t[q], "right")) - 1
            out[q] = i >= 0 and bool(self.t1[k0[q] + i] >= t[q])
        return out


def _frame(p0: Vec, u: Vec, xy: F) -> tuple[F, F]:
    """Reflectors in the line's frame: foot-point parameter ``t`` and lateral offset (left +)."""
    ux, uy = float(u[0]), float(u[1])
    rx = xy[:, 0] - float(p0[0])
    ry = xy[:, 1] - float(p0[1])
    return rx * ux + ry * uy, ry * ux - rx * uy


def _quad_ge0(a2: F, a1: F, a0: F) -> tuple[F, F, F, F]:
    """``{t : a2 t^2 + a1 t + a0 >= 0}`` as two closed intervals ``[l1, h1], [l2, h2]`` (empty: l > h)."""
    inf = np.inf
    n = len(a2)
    l1, h1 = np.full(n, inf), np.full(n, -inf)
    l2, h2 = np.full(n, inf), np.full(n, -inf)
    disc = a1 * a1 - 4.0 * a2 * a0
    sq = np.sqrt(np.maximum(disc, 0.0))
    qq = -0.5 * (a1 + np.where(a1 >= 0, sq, -sq))
    with np.errstate(divide="ignore", invalid="ignore"):
        ra = np.where(a2 != 0, qq / np.where(a2 != 0, a2, 1.0), np.nan)
        rb = np.where(qq != 0, a0 / np.where(qq != 0, qq, 1.0), np.nan)
    rlo = np.fmin(ra, rb)
    rhi = np.fmax(ra, rb)
    rlo = np.where(np.isnan(rlo), rhi, rlo)
    rhi = np.where(np.isnan(rhi), rlo, rhi)
    pos = a2 > 0
    neg = a2 < 0
    lin = a2 == 0
    # a2 > 0: everywhere when the discriminant is not positive, else outside the roots
    allp = pos & (disc <= 0)
    l1[allp], h1[allp] = -inf, inf
    two = pos & (disc > 0)
    l1[two], h1[two] = -inf, rlo[two]
    l2[two], h2[two] = rhi[two], inf
    # a2 < 0: between the roots
    btw = neg & (disc >= 0)
    l1[btw], h1[btw] = rlo[btw], rhi[btw]
    # linear
    up = lin & (a1 > 0)
    dn = lin & (a1 < 0)
    cst = lin & (a1 == 0) & (a0 >= 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        root = -a0 / np.where(a1 != 0, a1, 1.0)
    l1[up], h1[up] = root[up], inf
    l1[dn], h1[dn] = -inf, root[dn]
    l1[cst], h1[cst] = -inf, inf
    return l1, h1, l2, h2


def candidate_stretches(p0: Vec, u: Vec, t_lo: float, t_hi: float, refl: Reflectors,
                        rule: LidarRule, heading: int | None = None,
                        idx: Any = None) -> Stretches:
    """Rules 1-3 (and 2 when ``heading`` is +1 or -1: the lidar faces ``heading * u``) along the
    line ``P0 + t u``, ``t`` in ``[t_lo, t_hi]``, in closed form. ``idx`` restricts the reflectors.

    >>> r = Reflectors.cylinders([[5.0, 0.5]])
    >>> s = candidate_stretches((0, 0), (1, 0), -10, 30, r, LidarRule(max_range=4.0))
    >>> [(round(a, 4), round(b, 4)) for a, b in s.of(0)]
    [(1.0314, 5.0), (5.0, 8.9686)]
    """
    jj = np.arange(len(refl)) if idx is None else np.asarray(idx, dtype=np.int64).reshape(-1)
    xy = refl.xy[jj]
    tj, hj = _frame(p0, u, xy)
    half = refl.half[jj]
    kind = refl.kind[jj]
    cyl = kind == CYLINDER
    dmax = np.minimum(rule.max_range, rule.max_full_hit(refl.size[jj]))
    dmin = np.where(cyl, np.maximum(rule.min_range, half), rule.min_range)
    h2 = hj * hj
    ok = h2 <= dmax * dmax
    out_o = np.sqrt(np.maximum(dmax * dmax - h2, 0.0))
    out_i = np.sqrt(np.maximum(dmin * dmin - h2, 0.0))
    # pieces: (piece row, lo, hi); two per reflector (before and after its foot point)
    rows = np.concatenate([np.arange(len(jj)), np.arange(len(jj))])
    lo = np.concatenate([tj - out_o, tj + out_i])
    hi = np.concatenate([tj - out_i, tj + out_o])
    keep = np.concatenate([ok, ok])
    # a touching inner circle leaves one point between the pieces: harmless
    lo = np.maximum(lo, t_lo)
    hi = np.minimum(hi, t_hi)
    if heading in (1, -1) and not rule.full_circle:
        half_fov = rule.fov / 2.0
        ah = np.abs(np.concatenate([hj, hj]))
        tt = np.concatenate([tj, tj])
        if half_fov <= 0:
            keep &= False
        else:
            cot = math.cos(half_fov) / math.sin(half_fov) if half_fov < math.pi else -np.inf
            with np.errstate(invalid="ignore"):
                reach = np.where(ah > 0, ah * cot, 0.0)
            if heading == 1:
                hi = np.minimum(hi, tt - reach)
            else:
                lo = np.maximum(lo, tt + reach)
    fl = np.flatnonzero(~cyl)
    if len(fl):
        # a flat reflector: incidence within max_incidence (a cone from Q: one interval on the
        # line) and full hit width * n.(L - Q) >= res * d^2 (a quadratic: one interval)
        f = refl.facing[jj[fl]]
        ux, uy = float(u[0]), float(u[1])
        nt = np.cos(f) * ux + np.sin(f) * uy
        nh = np.sin(f) * ux - np.cos(f) * uy  # the normal's lateral component (left +)
        # g(t) = n.(L - Q) = nt (t - tj) - nh hj
        g1, g0 = nt, -nt * tj[fl] - nh * hj[fl]
        # d^2 = t^2 - 2 tj t + tj^2 + hj^2
        e1, e0 = -2.0 * tj[fl], tj[fl] ** 2 + hj[fl] ** 2
        cm = np.cos(np.minimum(refl.max_incidence[jj[fl]], math.pi / 2))
        # incidence: g >= 0 and g^2 - cm^2 d^2 >= 0
        a2 = g1 * g1 - cm * cm
        a1 = 2 * g1 * g0 - cm * cm * e1
        a0 = g0 * g0 - cm * cm * e0
        l1, h1, l2, h2_ = _quad_ge0(a2, a1, a0)
        gl, gh = _half_line_ge0(g1, g0)
        # full hit: res d^2 - w g <= 0  <=>  -res d^2 + w g >= 0
        w = refl.size[jj[fl]]
        b2 = np.full(len(fl), -rule.resolution)
        b1 = -rule.resolution * e1 + w * g1
        b0 = -rule.resolution * e0 + w * g0
        m1, n1, m2, n2 = _quad_ge0(b2, b1, b0)
        # the incidence set is convex (a cone cut by a line): the hull of its pieces within g >= 0
        ia = np.fmin(np.where(np.maximum(l1, gl) <= np.minimum(h1, gh), np.maximum(l1, gl), np.inf),
                     np.where(np.maximum(l2, gl) <= np.minimum(h2_, gh), np.maximum(l2, gl), np.inf))
        ib = np.fmax(np.where(np.maximum(l1, gl) <= np.minimum(h1, gh), np.minimum(h1, gh), -np.inf),
                     np.where(np.maximum(l2, gl) <= np.minimum(h2_, gh), np.minimum(h2_, gh), -np.inf))
        fa = np.fmin(m1, m2)  # b2 < 0: a single interval [m1, n1]
        fb = np.fmax(np.where(n1 >= m1, n1, -np.inf), np.where(n2 >= m2, n2, -np.inf))
        ca = np.maximum(ia, fa)
        cb = np.minimum(ib, fb)
        for side in (0, len(jj)):
            r = fl + side
            lo[r] = np.maximum(lo[r], ca)
            hi[r] = np.minimum(hi[r], cb)
    keep &= hi > lo
    return Stretches.make(jj[rows[keep]], lo[keep], hi[keep])


def _half_line_ge0(a1: F, a0: F) -> tuple[F, F]:
    """``{t : a1 t + a0 >= 0}`` as ``[lo, hi]`` (empty: lo > hi)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        root = -a0 / np.where(a1 != 0, a1, 1.0)
    lo = np.where(a1 > 0, root, -np.inf)
    hi = np.where(a1 < 0, root, np.inf)
    none = (a1 == 0) & (a0 < 0)
    lo = np.where(none, np.inf, lo)
    hi = np.where(none, -np.inf, hi)
    return lo, hi


def subtract_stretches(a: Stretches, b: Stretches) -> Stretches:
    """``a`` minus the union of ``b``, per reflector (one sweep over all reflectors at once)."""
    if not len(a) or not len(b):
        return a
    return Stretches(*subtract_intervals(a.refl, a.t0, a.t1, b.refl, b.t0, b.t1))
