"""Reflector detections -> association -> pose fix.

A *detection* is the range and bearing from the lidar to a reflector's centre (bearing relative
to the lidar's forward axis, counter-clockwise positive). A *fix* is the lidar's pose
``(x, y, heading)`` in the map frame.

Pipeline of :meth:`Localizer.locate_batch` (and of :meth:`Localizer.locate`, which is the same
code on a batch of one), vectorised over scans and detections:

1. **Coarse association, near first.** Each detection is projected into the map with the prior
   (dead-reckoned) pose and matched to its nearest reflector through a KD-tree over the layout.
   Only the nearest few detections take part, because a heading error of the prior displaces a
   detection by ``range x error``: the gate grows with range and is capped below half the
   reflector spacing so that a regular grid cannot alias. A detection whose second-nearest
   reflector is inside the gate too is *ambiguous* and left out. Rigid distances then vote:
   true associations keep the distances between detections equal to the distances between their
   reflectors whatever the prior's error, false returns do not; the largest group of mutually
   consistent associations (a greedy clique, most-consistent first) wins.
2. **Coarse pose**: weighted 2-D Procrustes (closed form) on that group, then one Gauss-Newton
   step on ranges and bearings (Procrustes leaves the heading loose when the group is near).
3. **Fine association, twice**: every detection re-projected with the current pose and
   re-matched with a gate of 5 sigma (measurement noise plus the pose's propagated uncertainty);
   the second round, after a Gauss-Newton step, re-checks the two nearest reflectors found in
   the first (no second KD query). One detection per reflector (the closer one wins).
4. **Weighted least squares**: Gauss-Newton on ranges and bearings, weights ``1/sigma^2`` from the
   lidar's noise, with residual gating (a detection whose normalised residual exceeds the 99.9 %
   chi-square point of two degrees of freedom is dropped, worst first) so one false association
   cannot pull the pose; covariance ``(J^T W J)^-1``.
5. **Refusal** instead of a wrong answer: fewer than two associated reflectors, an ambiguous
   association, residuals inconsistent with the noise (chi-square test of the whole fix), or a
   fix farther from the prior than the association gate assumed (the prior was wrong).

Known limit (METHOD.md section 7): on a regular grid a prior off by about one reflector spacing
associates every detection with the neighbouring reflector, consistently; such a fix passes every
test and is wrong by one spacing. Only a prior well within ``prior_position_gate_m`` (0.3 x the
spacing by default) is safe.

:func:`two_reflector_fix` is the paper's fix (METHOD.md section 3) exactly as written;
:meth:`Localizer.paper_fix` applies it to the left/right reflector pair nearest ahead.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from reflectorcli.geometry.neighbours import PointTree

from reflectorcli.geometry.angles import wrap_angle

if TYPE_CHECKING:  # pragma: no cover
    from reflectorcli.model.layout import Layout
    from reflectorcli.model.topology import LidarParams

__all__ = [
    "Fix",
    "FixBatch",
    "Localizer",
    "two_reflector_fix",
    "two_reflector_fix_sines",
    "pad_scans",
    "simulate_detections",
    "REASONS",
]

#: Refusal reasons, indexed by :attr:`FixBatch.code` (0 = ok).
REASONS: tuple[str, ...] = (
    "",
    "fewer than two reflectors associated",
    "ambiguous association",
    "residuals inconsistent with the lidar noise",
    "fix disagrees with the prior by more than the association gate (prior wrong?)",
)
_OK, _FEW, _AMBIG, _CHI2, _PRIOR = range(5)
#: Significance of the chi-square tests (per-detection gating and whole-fix consistency).
_ALPHA = 1e-3
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Fix:
    """One pose fix (or a refusal).

    Attributes
    ----------
    ok : bool
        True when the fix is trusted.
    x, y, heading : float
        Lidar pose in the map frame, heading in radians (NaN when not ok).
    cov : ndarray, shape (3, 3)
        Covariance of ``(x, y, heading)``; NaN-filled when not ok.
    std_m : float
        Square root of the largest eigenvalue of the 2x2 position covariance (NaN when not ok).
    used : ndarray of int64
        Indices of the reflectors the fix used, in detection order.
    rejected : int
        Detections matching nothing or gated out as false returns.
    reason : str
        ``""`` when ok, otherwise why the fix was refused.
    assoc : ndarray of int64
        Per detection: the reflector index it was associated with, or -1.
    chi2 : float
        Sum of squared normalised residuals of the used detections.
    dof : int
        Degrees of freedom of that sum (``2 * len(used) - 3``).
    """

    ok: bool
    x: float
    y: float
    heading: float
    cov: NDArray[np.float64]
    std_m: float
    used: NDArray[np.int64]
    rejected: int
    reason: str
    assoc: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    chi2: float = float("nan")
    dof: int = 0

    @property
    def pose(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.heading)


@dataclass(frozen=True, eq=False)
class FixBatch:
    """Fixes of many scans as arrays (struct of arrays); :meth:`fix` gives one :class:`Fix`.

    ``pose`` is ``(S, 3)``, ``cov`` ``(S, 3, 3)``, ``assoc`` ``(S, N)`` (padded with -1),
    ``n_det`` each scan's row length (up to its last finite range), ``code`` indexes :data:`REASONS`.
    """

    ok: NDArray[np.bool_]
    pose: NDArray[np.float64]
    cov: NDArray[np.float64]
    std_m: NDArray[np.float64]
    assoc: NDArray[np.int64]
    n_det: NDArray[np.int64]
    rejected: NDArray[np.int64]
    code: NDArray[np.int64]
    chi2: NDArray[np.float64]
    dof: NDArray[np.int64]

    def __len__(self) -> int:
        return len(self.ok)

    def reason(self, i: int) -> str:
        return REASONS[int(self.code[i])]

    def fix(self, i: int) -> Fix:
        a = self.assoc[i, : int(self.n_det[i])]
        ok = bool(self.ok[i])
        x, y, h = (float(v) for v in self.pose[i])
        return Fix(ok, x, y, h, self.cov[i].copy(), float(self.std_m[i]), a[a >= 0].astype(np.int64),
                   int(self.rejected[i]), REASONS[int(self.code[i])], a.copy(), float(self.chi2[i]),
                   int(self.dof[i]))

    def fixes(self) -> list[Fix]:
        return [self.fix(i) for i in range(len(self))]


def pad_scans(scans: Sequence[tuple[ArrayLike, ArrayLike]]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Stack ``[(ranges, bearings), ...]`` of unequal lengths into ``(S, N)`` arrays padded with NaN."""
    n = max((len(np.atleast_1d(r)) for r, _ in scans), default=0)
    rng = np.full((len(scans), max(n, 1)), np.nan)
    brg = np.full((len(scans), max(n, 1)), np.nan)
    for i, (r, b) in enumerate(scans):
        r = np.asarray(r, float).ravel()
        rng[i, : len(r)] = r
        brg[i, : len(r)] = np.asarray(b, float).ravel()
    return rng, brg


_wrap = wrap_angle


def two_reflector_fix(a_xy: ArrayLike, b_xy: ArrayLike, d1: float, alpha: float, d2: float,
                      beta: float) -> tuple[float, float, float]:
    """The paper's fix (METHOD.md section 3), exactly as written.

    Reflectors A (left) and B (right) of the next grid line, with known map positions; measured
    ranges ``d1 = AC``, ``d2 = BC`` and bearings ``alpha`` (to A), ``beta`` (to B) in radians,
    counter-clockwise from the lidar's forward axis. In the frame of the grid line (x along the
    road towards the line, ``A = (0, +w/2)``, ``B = (0, -w/2)``)::

        y = (BC^2 - AC^2) / (2 w)        lateral offset of C (+ = left)
        k = sqrt(AC^2 - (w/2 - y)^2)     distance still to go to the grid line
        heading = bearing of A in the map - alpha

    ``beta`` does not enter the formulas (the paper uses it in the law-of-sines variant, see
    :func:`two_reflector_fix_sines`); it is kept in the signature because the paper measures it.
    When noise makes ``AC^2 < (w/2 - y)^2`` the root is clipped at 0 (C on the grid line).

    Returns
    -------
    (x, y, heading) of the lidar in the map frame, heading in radians.

    Examples
    --------
    >>> x, y, h = two_reflector_fix((1, 0.5), (1, -0.5), math.hypot(2, 0.5), math.atan2(0.5, 2),
    ...                             math.hypot(2, 0.5), math.atan2(-0.5, 2))
    >>> round(x, 12), round(y, 12), round(h, 12)
    (-1.0, 0.0, 0.0)
    """
    ax, ay = float(np.asarray(a_xy, float)[0]), float(np.asarray(a_xy, float)[1])
    bx, by = float(np.asarray(b_xy, float)[0]), float(np.asarray(b_xy, float)[1])
    w = math.hypot(ax - bx, ay - by)
    yoff = (d2 * d2 - d1 * d1) / (2.0 * w)
    k = math.sqrt(max(d1 * d1 - (w / 2.0 - yoff) ** 2, 0.0))
    return _grid_line_pose(ax, ay, bx, by, w, k, yoff, alpha)


def two_reflector_fix_sines(a_xy: ArrayLike, b_xy: ArrayLike, d1: float, alpha: float, d2: float,
                            beta: float) -> tuple[float, float, float]:
    """The paper's Fig. 3 form of the same fix: law of sines for the angle at A, then Pythagoras.

    The angle at the lidar is ``alpha - beta``; ``sin(angle A) = BC sin(C) / w``, with the obtuse
    branch chosen when ``BC^2 > AC^2 + w^2``. Then ``l = AC cos(angle A)`` is the distance from A
    to the foot of C on the grid line, ``y = w/2 - l``, ``k = AC sin(angle A)``. Agrees with
    :func:`two_reflector_fix` on exact data (the tests check it).
    """
    ax, ay = float(np.asarray(a_xy, float)[0]), float(np.asarray(a_xy, float)[1])
    bx, by = float(np.asarray(b_xy, float)[0]), float(np.asarray(b_xy, float)[1])
    w = math.hypot(ax - bx, ay - by)
    angle_c = float(_wrap(np.asarray(alpha - beta)))
    s = max(-1.0, min(1.0, d2 * math.sin(angle_c) / w))
    angle_a = math.asin(s)
    if d2 * d2 > d1 * d1 + w * w:  # the angle at A is obtuse
        angle_a = math.pi - angle_a
    l_dist = d1 * math.cos(angle_a)
    k = d1 * math.sin(angle_a)
    yoff = w / 2.0 - l_dist
    return _grid_line_pose(ax, ay, bx, by, w, k, yoff, alpha)


def _grid_line_pose(ax: float, ay: float, bx: float, by: float, w: float, k: float, yoff: float,
                    alpha: float) -> tuple[float, float, float]:
    """The lidar's map pose from the paper's grid-line frame: ``k`` still to go to the line through
    A (left) and B (right), ``yoff`` left of the road centre, ``alpha`` the bearing of A."""
    # unit vector to the left of travel (B -> A) and the travel direction (left rotated by -90 deg)
    lx, ly = (ax - bx) / w, (ay - by) / w
    ux, uy = ly, -lx
    mx, my = (ax + bx) / 2.0, (ay + by) / 2.0
    cx = mx - k * ux + yoff * lx
    cy = my - k * uy + yoff * ly
    heading = math.atan2(ay - cy, ax - cx) - alpha
    heading = wrap_angle(heading)
    return cx, cy, heading


class Localizer:
    """Pose fixes against a fixed set of reflectors.

    Parameters
    ----------
    reflectors_xy : array (R, 2)
        Reflector centres in the map frame.
    range_std_m, bearing_std_rad : float
        The lidar's noise (1 sigma) on a reflector-centre range and bearing.
    max_range_m : float
        Detections farther than this are ignored (counted as rejected).
    ids : sequence of str, optional
        Reflector ids, for reports (:meth:`ids_of`).
    prior_position_gate_m : float, optional
        Largest position error of the prior that association tolerates. Default: 0.3 x the median
        nearest-neighbour spacing of the reflectors (0.3 m on a 1 m grid).
    prior_heading_gate_rad : float
        Largest heading error of the prior that association tolerates (default 3 degrees).
    coarse_count : int
        How many of the nearest detections take part in the coarse association.

    Examples
    --------
    Three reflectors, a lidar at (1, 0) heading +y, exact detections and a prior 5 cm off:

    >>> loc = Localizer([(0, 2), (2, 2), (1, 3)], range_std_m=0.01, bearing_std_rad=0.002)
    >>> r = [math.hypot(-1, 2), math.hypot(1, 2), 3.0]
    >>> b = [math.atan2(1, 2), math.atan2(-1, 2), 0.0]   # CCW from the lidar's forward axis
    >>> fix = loc.locate((1.05, 0.0, math.pi / 2), r, b)
    >>> fix.ok, round(fix.x, 9), round(fix.y, 9), round(math.degrees(fix.heading), 9), fix.used.tolist()
    (True, 1.0, 0.0, 90.0, [0, 1, 2])
    >>> loc.locate((1.05, 0.0, math.pi / 2), r[:1], b[:1]).reason
    'fewer than two reflectors associated'
    """

    def __init__(self, reflectors_xy: ArrayLike, *, range_std_m: float, bearing_std_rad: float,
                 max_range_m: float = 30.0, ids: Sequence[str] | None = None,
                 prior_position_gate_m: float | None = None, prior_heading_gate_rad: float = math.radians(3.0),
                 coarse_count: int = 10, reflector_radius_m: float = 0.0, beam_width_m: float = 0.0,
                 divergence_rad: float = 0.0, edge_margin_m: float = 0.02) -> None:
        xy = np.ascontiguousarray(np.asarray(reflectors_xy, float).reshape(-1, 2))
        if ids is not None and len(ids) != len(xy):
            raise ValueError(f"{len(ids)} ids for {len(xy)} reflectors")
        self.xy = xy
        self.ids: tuple[str, ...] | None = tuple(ids) if ids is not None else None
        # noise floors keep the weights finite for an ideal (noise-free) lidar
        self.range_std = max(float(range_std_m), 1e-6)
        self.bearing_std = max(float(bearing_std_rad), 1e-8)
        self.max_range = float(max_range_m)
        self.tree = PointTree(xy) if len(xy) else None
        if len(xy) >= 2:
            d, _ = self.tree.query(xy, k=2)  # type: ignore[union-attr]
            self.spacing = float(np.median(np.asarray(d)[:, 1]))
        else:
            self.spacing = 1.0
        self.position_gate = (0.3 * self.spacing if prior_position_gate_m is None
                              else float(prior_position_gate_m))
        self.heading_gate = float(prior_heading_gate_rad)
        # coarse gates stay below half the spacing: a grid shifted by one spacing must not match
        self.gate_cap = 0.45 * self.spacing
        self.coarse_count = int(coarse_count)
        from reflectorcli.localize import chi2_table  # scipy.special's chdtri, stored

        if _ALPHA == chi2_table.ALPHA:
            self._chi2_gate, self._chi2_table = chi2_table.GATE, chi2_table.TABLE
        else:
            table = chi2_table.generate(_ALPHA)
            self._chi2_gate, self._chi2_table = float(table[2]), table
        #: the edge filter (rule 5's edges seen in the scan itself; 0: off): a detection within one
        #: beam footprint (widened by ``edge_margin_m``) in angle of a nearer one is a partly hidden
        #: reflector's biased centre and is left out of the fine fit
        self.edge_radius = max(float(reflector_radius_m), 0.0)
        self.edge_beam = float(beam_width_m) + float(edge_margin_m)
        self.edge_divergence = float(divergence_rad)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_layout(cls, layout: Layout, lidar: LidarParams, *, edge_filter: bool = False, **kw: Any) -> Localizer:
        """A localizer over a layout's reflectors with the map's lidar noise and range; with
        ``edge_filter`` the edge filter for the layout's reflector size and the lidar's footprint."""
        if edge_filter:
            kw.setdefault("reflector_radius_m", 0.5 * float(layout.diameter))
            kw.setdefault("beam_width_m", float(getattr(lidar, "beam_width", 0.0)))
            kw.setdefault("divergence_rad", float(getattr(lidar, "divergence", 0.0)))
        return cls(layout.xy, range_std_m=lidar.range_noise, bearing_std_rad=lidar.bearing_noise,
                   max_range_m=lidar.max_range, ids=layout.ids, **kw)

    def __len__(self) -> int:
        return len(self.xy)

    def ids_of(self, used: NDArray[np.int64]) -> list[str]:
        """Reflector ids of indices (``R<index>`` when the localizer has no ids)."""
        if self.ids is None:
            return [f"R{int(k)}" for k in used]
        return [self.ids[int(k)] for k in used]

    # ------------------------------------------------------------------ one scan
    def locate(self, prior: tuple[float, float, float] | ArrayLike, ranges: ArrayLike, bearings: ArrayLike) -> Fix:
        """Fix from one scan: ``prior`` = dead-reckoned ``(x, y, heading rad)`` of the lidar,
        ``ranges`` (m) and ``bearings`` (rad, CCW from the lidar's forward axis) of detections."""
        r = np.asarray(ranges, float).reshape(1, -1)
        b = np.asarray(bearings, float).reshape(1, -1)
        if r.shape != b.shape:
            raise ValueError(f"{r.shape[1]} ranges but {b.shape[1]} bearings")
        fix = self.locate_batch(np.asarray(prior, float).reshape(1, 3), r, b).fix(0)
        if len(fix.assoc) < r.shape[1]:  # trailing NaN detections: still one entry each
            fix = replace(fix, assoc=np.r_[fix.assoc, np.full(r.shape[1] - len(fix.assoc), -1, np.int64)])
        return fix

    # ------------------------------------------------------------------ many scans
    def locate_many(self, priors: ArrayLike, scans: Sequence[tuple[ArrayLike, ArrayLike]]) -> list[Fix]:
        """:meth:`locate` for many scans at once (vectorised): ``priors (S, 3)`` and
        ``[(ranges, bearings), ...]`` of any lengths; one :class:`Fix` per scan, in order."""
        r, b = pad_scans(scans)
        fixes = self.locate_batch(priors, r, b).fixes()
        return [f if len(f.assoc) == len(np.atleast_1d(sr)) else
                replace(f, assoc=np.r_[f.assoc, np.full(len(np.atleast_1d(sr)) - len(f.assoc), -1, np.int64)])
                for f, (sr, _) in zip(fixes, scans)]

    def locate_batch(self, priors: ArrayLike, ranges: ArrayLike, bearings: ArrayLike, *,
                     chunk: int = 512) -> FixBatch:
        """Fixes of ``S`` scans at once: ``priors (S, 3)``, ``ranges``/``bearings`` ``(S, N)`` padded
        with NaN (see :func:`pad_scans`). Same results as :meth:`locate` scan by scan (to rounding).

        Scans are processed in chunks of similar length (sorted by their number of detections),
        so padding costs little and memory stays bounded.
        """
        prior = np.asarray(priors, float).reshape(-1, 3)
        rng = np.asarray(ranges, float)
        brg = np.asarray(bearings, float)
        if rng.ndim == 1:
            rng, brg = rng.reshape(len(prior), -1), brg.reshape(len(prior), -1)
        if rng.shape != brg.shape or len(rng) != len(prior):
            raise ValueError(f"priors {prior.shape}, ranges {rng.shape}, bearings {brg.shape} do not match")
        S, N = rng.shape
        if S <= chunk:
            return self._locate_core(prior, rng, brg)
        fin = np.isfinite(rng)
        width = np.where(fin.any(1), N - np.argmax(fin[:, ::-1], 1), 0)
        order = np.argsort(width, kind="stable")
        parts = []
        for s in range(0, S, chunk):
            sel = order[s: s + chunk]
            w = max(int(width[sel].max()), 1)
            parts.append((sel, self._locate_core(prior[sel], rng[sel, :w], brg[sel, :w])))
        out = {f: np.empty((S, *getattr(parts[0][1], f).shape[1:]), getattr(parts[0][1], f).dtype)
               for f in ("ok", "pose", "cov", "std_m", "n_det", "rejected", "code", "chi2", "dof")}
        assoc = np.full((S, N), -1, np.int64)
        for sel, fb in parts:
            for f, arr in out.items():
                arr[sel] = getattr(fb, f)
            assoc[sel, : fb.assoc.shape[1]] = fb.assoc
        return FixBatch(out["ok"], out["pose"], out["cov"], out["std_m"], assoc, out["n_det"], out["rejected"],
                        out["code"], out["chi2"], out["dof"])

    def _locate_core(self, prior: NDArray[np.float64], rng: NDArray[np.float64],
                     brg: NDArray[np.float64]) -> FixBatch:
        # absurd priors (far outside any layout) may overflow squares; they end refused
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return self._locate_core_(prior, rng, brg)

    def _locate_core_(self, prior: NDArray[np.float64], rng: NDArray[np.float64],
                      brg: NDArray[np.float64]) -> FixBatch:
        S, N = rng.shape
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(rng) & np.isfinite(brg) & (rng > 0) & (rng <= self.max_range)
        fin = np.isfinite(rng)
        n_fin = fin.sum(1).astype(np.int64)
        # a scan's row runs to its last finite range; NaN after that is padding
        n_det = (np.where(fin.any(1), N - np.argmax(fin[:, ::-1], 1), 0) if N else np.zeros(S)).astype(np.int64)
        rng = np.where(valid, rng, 0.0)
        brg = np.where(valid, brg, 0.0)
        code = np.where(np.isfinite(prior).all(1), _OK, _FEW).astype(np.int64)
        assoc = np.full((S, N), -1, np.int64)
        pose = np.full((S, 3), np.nan)
        cov = np.full((S, 3, 3), np.nan)
        chi2 = np.full(S, np.nan)
        dof = np.zeros(S, np.int64)
        if S == 0 or N == 0 or self.tree is None or len(self.xy) < 2:
            code[:] = _FEW
            return self._result(code, pose, cov, assoc, n_det, n_fin, chi2, dof)
        sr2, sb2 = self.range_std**2, self.bearing_std**2
        meas_var = sr2 + rng * rng * sb2  # (S, N) positional variance of a detection
        px, py = rng * np.cos(brg), rng * np.sin(brg)  # detections in the lidar frame

        # ---- 1. coarse association of the nearest detections with the prior
        K = min(self.coarse_count, N)
        key = np.where(valid, rng, np.inf)
        near = np.argsort(key, axis=1, kind="stable")[:, :K] if K < N else np.broadcast_to(np.arange(N), (S, N))
        rows = np.arange(S)[:, None]
        cr, cpx, cpy, cvar = rng[rows, near], px[rows, near], py[rows, near], meas_var[rows, near]
        cvalid = valid[rows, near]
        mx, my = _to_map(prior, cpx, cpy)
        gate = np.minimum(self.position_gate + cr * self.heading_gate + 3.0 * np.sqrt(cvar), self.gate_cap)
        cidx, cm, camb, _ = self._associate(mx, my, gate, cvalid)
        cm &= ~camb
        # rigid-distance consistency vote
        dp = np.hypot(cpx[:, :, None] - cpx[:, None, :], cpy[:, :, None] - cpy[:, None, :])
        qx, qy = self.xy[cidx, 0], self.xy[cidx, 1]
        dq = np.hypot(qx[:, :, None] - qx[:, None, :], qy[:, :, None] - qy[:, None, :])
        tol = 4.0 * np.sqrt(cvar[:, :, None] + cvar[:, None, :]) + 1e-3
        cons = (np.abs(dp - dq) <= tol) & cm[:, :, None] & cm[:, None, :]
        cons &= cidx[:, :, None] != cidx[:, None, :]
        cons |= np.eye(K, dtype=bool)[None] & cm[:, :, None]
        count = cons.sum(2)
        # greedy clique, most-consistent first: a detection joins only when it is consistent with
        # every member so far (being consistent with the best one alone lets a false return in
        # that happens to match one or two distances)
        order = np.argsort(-count, axis=1, kind="stable")
        inl = np.zeros((S, K), bool)
        rows1 = np.arange(S)
        # unmatched detections count 0 and sort last: the loop stops at the most matched in a scan
        for step in range(int(cm.sum(1).max()) if S else 0):
            j = order[:, step]
            cj = cons[rows1, j]
            inl[rows1, j] = cm[rows1, j] & ~np.any(inl & ~cj, axis=1)
        nbest = inl.sum(1)
        # a second, disjoint group as large as the best one: the scan fits two places equally well
        rival = np.where(inl | ~cm, 0, (cons & ~inl[:, None, :]).sum(2)).max(1)
        ambig_coarse = (rival >= nbest) & (nbest >= 2)
        few_coarse = nbest < 2
        code[few_coarse] = np.where(camb[few_coarse].any(1), _AMBIG, _FEW)
        code[ambig_coarse] = _AMBIG
        live = code == _OK
        # ---- 2. coarse pose: weighted Procrustes on the consistent group, then one GN step
        w = np.where(inl & live[:, None], 1.0 / cvar, 0.0)
        cpose = _procrustes(cpx, cpy, qx, qy, w, prior)
        u_coarse = inl & live[:, None]
        # Procrustes weighs every point alike in x and y, which for near reflectors leaves the
        # heading loose; one Gauss-Newton step gives the coarse set's own least-squares pose, and
        # the information matrix that bounds the fine gates
        cpose, H, _ = self._gn_step(cpose, cr, _brg_of(cpx, cpy), qx, qy, u_coarse)
        # ---- 3. fine association of every detection, twice: with the coarse pose, then with
        # the pose refined from that, each time gated by the pose's propagated uncertainty
        p = cpose
        sel = valid & live[:, None]
        if self.edge_radius > 0:
            sel &= ~self._edges(rng, brg, valid)
        cand = None
        for rounds in ((False,), (False, True, True)):
            pcov = _inv3(H, live)
            mx, my = _to_map(p, px, py)
            pvar = pcov[:, 0, 0, None] + pcov[:, 1, 1, None] + rng * rng * pcov[:, 2, 2, None]
            pvar = np.where(np.isfinite(pvar) & (pvar >= 0), pvar, np.inf)
            gate = np.minimum(5.0 * np.sqrt(meas_var + pvar) + 1e-3, self.gate_cap)
            if cand is None:
                idx, m, amb, cand = self._associate(mx, my, gate, sel)
            else:
                # the refined pose moves projections by far less than the first gate: the two
                # nearest reflectors found then are still the only candidates (no second KD query)
                idx, m, amb = self._reassociate(mx, my, gate, sel, cand)
            m &= ~amb
            qx, qy = self.xy[idx, 0], self.xy[idx, 1]
            # ---- 4. Gauss-Newton with residual gating: each round drops gross outliers and the
            # worst detection beyond the gate (at the current pose) before stepping, so one false
            # association cannot pull the pose; a fixed number of rounds keeps it vectorised
            used = m.copy()
            for gate_worst in rounds:
                p, H, z = self._gn_step(p, rng, brg, qx, qy, used, gate_worst=gate_worst)
        # the last step started from a converged pose (it moves it by a tiny fraction of sigma), so
        # its residuals and information matrix are those of the final pose: they decide the
        # chi-square test and the covariance without another pass
        nused = used.sum(1)
        chi2 = np.where(used, z, 0.0).sum(1)
        dof = np.maximum(2 * nused - 3, 0)
        live = code == _OK
        few = live & (nused < 2)
        code[few] = np.where(amb[few].any(1), _AMBIG, _FEW)
        live = code == _OK
        code[live & ~np.isfinite(p).all(1)] = _FEW
        live = code == _OK
        cov = _inv3(H, live & (nused >= 2))
        thr = self._chi2_table[np.minimum(dof, len(self._chi2_table) - 1)]
        code[live & (dof > 0) & (chi2 > thr)] = _CHI2
        live = code == _OK
        dpos = np.hypot(p[:, 0] - prior[:, 0], p[:, 1] - prior[:, 1])
        dhead = np.abs(_wrap(p[:, 2] - prior[:, 2]))
        pstd = np.sqrt(np.maximum(cov[:, 0, 0] + cov[:, 1, 1], 0.0))
        hstd = np.sqrt(np.maximum(cov[:, 2, 2], 0.0))
        wrong_prior = live & ((dpos > self.position_gate + 3 * pstd) | (dhead > self.heading_gate + 3 * hstd))
        code[wrong_prior] = _PRIOR
        assoc = np.where(used, idx, -1)
        p = p.copy()
        p[:, 2] = _wrap(p[:, 2])
        return self._result(code, p, cov, assoc, n_det, n_fin, chi2, dof)

    # ------------------------------------------------------------------ the paper's fix
    def paper_fix(self, prior: ArrayLike, ranges: ArrayLike, bearings: ArrayLike, *,
                  fix: Fix | None = None) -> Fix:
        """The paper's two-reflector fix on a scan: associate as :meth:`locate` does, then take the
        nearest associated reflector ahead on the left (bearing in (0, 90) deg) as A and the nearest
        ahead on the right (bearing in (-90, 0) deg) as B. Refused when either is missing."""
        r = np.asarray(ranges, float).ravel()
        b = _wrap(np.asarray(bearings, float).ravel())
        f = fix if fix is not None else self.locate(prior, r, b)
        a = f.assoc
        nan3 = np.full((3, 3), np.nan)
        if not f.ok and f.reason != REASONS[_CHI2]:
            return Fix(False, math.nan, math.nan, math.nan, nan3, math.nan, np.zeros(0, np.int64),
                       f.rejected, f.reason, a)
        ahead = (a >= 0) & (np.abs(b) < math.pi / 2)
        left = np.flatnonzero(ahead & (b > 0))
        right = np.flatnonzero(ahead & (b < 0))
        if len(left) == 0 or len(right) == 0:
            return Fix(False, math.nan, math.nan, math.nan, nan3, math.nan, np.zeros(0, np.int64),
                       int((a < 0).sum()), "no reflector pair ahead (left and right)", a)
        i = left[np.argmin(r[left])]
        j = right[np.argmin(r[right])]
        x, y, h = two_reflector_fix(self.xy[a[i]], self.xy[a[j]], r[i], b[i], r[j], b[j])
        used = np.array([a[i], a[j]], np.int64)
        return Fix(True, x, y, h, nan3, math.nan, used, int((a < 0).sum()), "", a)

    # ------------------------------------------------------------------ internals
    def _associate(self, mx: NDArray[np.float64], my: NDArray[np.float64], gate: NDArray[np.float64],
                   valid: NDArray[np.bool_],
                   ) -> tuple[NDArray[np.int64], NDArray[np.bool_], NDArray[np.bool_], NDArray[np.int64]]:
        """Nearest reflector of each projected detection within its gate; one detection per
        reflector (the nearer wins); ``amb`` marks detections with two reflectors inside the gate.
        Also returns the two nearest reflectors ``(S, N, 2)`` (``len(self)`` where none)."""
        S, N = mx.shape
        R = len(self.xy)
        cand = np.full((S * N, 2), R, np.int64)
        dist = np.full((S * N, 2), np.inf)
        valid = valid & np.isfinite(mx) & np.isfinite(my)
        sel = np.flatnonzero(valid.ravel())
        if len(sel):
            pts = np.empty((len(sel), 2))
            pts[:, 0] = mx.ravel()[sel]
            pts[:, 1] = my.ravel()[sel]
            g = gate.ravel()[sel]
            d, k = self.tree.query(pts, k=2, distance_upper_bound=float(g.max()) * (1 + 1e-9))  # type: ignore[union-attr]
            cand[sel] = k
            dist[sel] = d
        cand = cand.reshape(S, N, 2)
        d0, d1 = dist[:, 0].reshape(S, N), dist[:, 1].reshape(S, N)
        m = valid & (d0 <= gate)
        amb = m & (d1 <= gate)
        idx = np.where(m, cand[:, :, 0], 0)
        return idx, _one_per_reflector(idx, m, d0), amb, cand

    def _reassociate(self, mx: NDArray[np.float64], my: NDArray[np.float64], gate: NDArray[np.float64],
                     valid: NDArray[np.bool_], cand: NDArray[np.int64],
                     ) -> tuple[NDArray[np.int64], NDArray[np.bool_], NDArray[np.bool_]]:
        """:meth:`_associate` restricted to the candidates found before, without a tree query."""
        R = len(self.xy)
        have = cand < R
        c = np.where(have, cand, 0)
        dx = self.xy[c, 0] - mx[:, :, None]
        dy = self.xy[c, 1] - my[:, :, None]
        d = np.where(have, np.hypot(dx, dy), np.inf)
        second = d[:, :, 1] < d[:, :, 0]
        d0 = np.where(second, d[:, :, 1], d[:, :, 0])
        d1 = np.where(second, d[:, :, 0], d[:, :, 1])
        m = valid & (d0 <= gate)
        amb = m & (d1 <= gate)
        idx = np.where(m, np.where(second, c[:, :, 1], c[:, :, 0]), 0)
        return idx, _one_per_reflector(idx, m, d0), amb

    def _edges(self, rng: NDArray[np.float64], brg: NDArray[np.float64], valid: NDArray[np.bool_],
               window: int = 3) -> NDArray[np.bool_]:
        """Detections that a nearer one comes within one beam footprint of in angle (rule 5 of
        the visibility rule, seen in the scan): a reflector partly hidden by a nearer one returns
        the centre of its visible part, a biased bearing. The neighbours compared are the
        ``window`` nearest in bearing on each side (the overlapping ones are next to each other).
        ``(S, N)`` mask."""
        S, N = rng.shape
        out = np.zeros((S, N), dtype=bool)
        nv = valid.sum(1)
        if N < 2 or not (nv >= 2).any():
            return out
        order = np.argsort(np.where(valid, brg, np.inf), axis=1, kind="stable")
        bs = np.take_along_axis(brg, order, 1)
        rs = np.take_along_axis(rng, order, 1)
        vs = np.take_along_axis(valid, order, 1)
        R = self.edge_radius
        with np.errstate(divide="ignore", invalid="ignore"):
            hw = np.arcsin(np.minimum(R / np.maximum(rs, R), 1.0))
            phi = self.edge_beam / np.maximum(rs, R) + self.edge_divergence
        pos = np.arange(N)[None, :]
        nvc = np.maximum(nv, 1)[:, None]
        rows = np.arange(S)[:, None]
        hit = np.zeros((S, N), dtype=bool)
        for off in range(1, min(window, N - 1) + 1):
            for sgn in (1, -1):
                k = (pos + sgn * off) % nvc  # circular among the valid ones (they sort first)
                gap = np.abs(_wrap(bs[rows, k] - bs)) - hw - hw[rows, k]
                hit |= vs & vs[rows, k] & (k != pos) & (rs[rows, k] < rs) & (gap <= phi)
        out[rows, order] = hit
        return out

    def _gn_step(self, p: NDArray[np.float64], rng: NDArray[np.float64], brg: NDArray[np.float64],
                 qx: NDArray[np.float64], qy: NDArray[np.float64], used: NDArray[np.bool_],
                 solve: bool = True, gate_worst: bool | None = None,
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """One Gauss-Newton step on range+bearing residuals; returns (new pose, J^T W J, z) where
        ``z`` is each detection's squared normalised residual at the *input* pose.

        With ``gate_worst`` not None, ``used`` is edited in place first: detections beyond 4x the
        chi-square gate are dropped, and with ``gate_worst`` True also the worst one beyond it.
        """
        dx = qx - p[:, 0, None]
        dy = qy - p[:, 1, None]
        r2 = np.maximum(dx * dx + dy * dy, 1e-12)
        rr = np.sqrt(r2)
        er = rng - rr
        eb = _wrap(brg - np.arctan2(dy, dx) + p[:, 2, None])
        z = er * er * (1.0 / self.range_std**2) + eb * eb * (1.0 / self.bearing_std**2)
        if gate_worst is not None:
            zz = np.where(used, z, -1.0)
            used &= zz <= 4.0 * self._chi2_gate
            if gate_worst:
                zz = np.where(used, zz, -1.0)
                worst = np.argmax(zz, 1)
                rows = np.arange(len(p))
                used[rows, worst] &= zz[rows, worst] <= self._chi2_gate
        wr = used * (1.0 / self.range_std**2)
        wb = used * (1.0 / self.bearing_std**2)
        a = wr / r2
        wbr = wb / r2
        c = wbr / r2
        H = np.empty((len(p), 3, 3))
        H[:, 0, 0] = (a * dx * dx + c * dy * dy).sum(1)
        H[:, 0, 1] = H[:, 1, 0] = ((a - c) * dx * dy).sum(1)
        H[:, 1, 1] = (a * dy * dy + c * dx * dx).sum(1)
        H[:, 0, 2] = H[:, 2, 0] = -(wbr * dy).sum(1)
        H[:, 1, 2] = H[:, 2, 1] = (wbr * dx).sum(1)
        H[:, 2, 2] = wb.sum(1)
        if not solve:
            return p, H, z
        ger = wr * er / rr
        geb = wbr * eb
        g = np.empty((len(p), 3))
        g[:, 0] = (geb * dy - ger * dx).sum(1)
        g[:, 1] = -(ger * dy + geb * dx).sum(1)
        g[:, 2] = -(wb * eb).sum(1)
        ok = H[:, 2, 2] >= 2.0 / self.bearing_std**2 * (1 - 1e-9)  # two or more detections used
        step = (_inv3(H, ok) @ g[:, :, None])[:, :, 0]
        step = np.where(np.isfinite(step), step, 0.0)
        return p + step, H, z

    def _result(self, code: NDArray[np.int64], pose: NDArray[np.float64], cov: NDArray[np.float64],
                assoc: NDArray[np.int64], n_det: NDArray[np.int64], n_fin: NDArray[np.int64],
                chi2: NDArray[np.float64],
                dof: NDArray[np.int64]) -> FixBatch:
        ok = code == _OK
        pose = np.where(ok[:, None], pose, np.nan)
        cov = np.where(ok[:, None, None], cov, np.nan)
        pos = cov[:, :2, :2]
        # largest eigenvalue of a symmetric 2x2 in closed form
        tr = pos[:, 0, 0] + pos[:, 1, 1]
        det = pos[:, 0, 0] * pos[:, 1, 1] - pos[:, 0, 1] ** 2
        lam = tr / 2 + np.sqrt(np.maximum(tr * tr / 4 - det, 0.0))
        std = np.sqrt(np.maximum(lam, 0.0))
        rejected = n_fin - (assoc >= 0).sum(1)
        return FixBatch(ok, pose, cov, std, assoc, n_det, rejected.astype(np.int64), code, chi2, dof)


def _one_per_reflector(idx: NDArray[np.int64], m: NDArray[np.bool_], dist: NDArray[np.float64]) -> NDArray[np.bool_]:
    """``m`` without the farther detections of a reflector claimed twice in one scan."""
    S, N = idx.shape
    key = np.where(m, idx, -1 - np.arange(N))  # unmatched detections never collide
    srt = np.sort(key, axis=1)
    rows = np.flatnonzero((srt[:, 1:] == srt[:, :-1]).any(1)) if N > 1 else np.zeros(0, np.int64)
    if len(rows) == 0:
        return m
    m = m.copy()
    for r in rows:  # rare: only scans where two detections claim one reflector
        hits = np.flatnonzero(m[r])
        order = hits[np.lexsort((dist[r, hits], idx[r, hits]))]
        dup = np.zeros(len(order), bool)
        dup[1:] = idx[r, order[1:]] == idx[r, order[:-1]]
        m[r, order[dup]] = False
    return m


def _to_map(pose: NDArray[np.float64], px: NDArray[np.float64],
            py: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    c, s = np.cos(pose[:, 2])[:, None], np.sin(pose[:, 2])[:, None]
    return pose[:, 0, None] + c * px - s * py, pose[:, 1, None] + s * px + c * py


def _brg_of(px: NDArray[np.float64], py: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.arctan2(py, px)


def _procrustes(px: NDArray[np.float64], py: NDArray[np.float64], qx: NDArray[np.float64],
                qy: NDArray[np.float64], w: NDArray[np.float64], fallback: NDArray[np.float64]) -> NDArray[np.float64]:
    """Weighted rigid fit map = R(theta) lidar + t, per scan, closed form."""
    sw = w.sum(1)
    ok = sw > 0
    sw = np.where(ok, sw, 1.0)
    pmx, pmy = (w * px).sum(1) / sw, (w * py).sum(1) / sw
    qmx, qmy = (w * qx).sum(1) / sw, (w * qy).sum(1) / sw
    ax, ay = px - pmx[:, None], py - pmy[:, None]
    bx, by = qx - qmx[:, None], qy - qmy[:, None]
    sin_t = (w * (ax * by - ay * bx)).sum(1)
    cos_t = (w * (ax * bx + ay * by)).sum(1)
    th = np.arctan2(sin_t, cos_t)
    c, s = np.cos(th), np.sin(th)
    tx = qmx - (c * pmx - s * pmy)
    ty = qmy - (s * pmx + c * pmy)
    out = np.stack([tx, ty, th], 1)
    return np.where(ok[:, None], out, fallback)


def _inv3_one(h: list[list[float]], ok: bool) -> NDArray[np.float64]:
    (a, b, c), (_, d, e), (_, _, f) = h
    A = d * f - e * e
    B = c * e - b * f
    C = b * e - c * d
    det = a * A + b * B + c * C
    if not ok or not math.isfinite(det) or abs(det) <= 1e-12 * (abs(a * d * f) + 1e-300):
        return np.full((3, 3), np.nan)
    k = 1.0 / det
    D, E, F = (a * f - c * c) * k, (b * c - a * e) * k, (a * d - b * b) * k
    return np.array([[A * k, B * k, C * k], [B * k, D, E], [C * k, E, F]])


def _inv3(H: NDArray[np.float64], ok: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Inverses of symmetric 3x3 matrices by the adjugate (vectorised; NaN where not ``ok`` or
    singular) - much cheaper than a batched LAPACK call for the tiny sizes here."""
    if len(H) == 1:  # one scan (the simulator's case): plain floats beat any numpy call
        return _inv3_one(H[0].tolist(), bool(ok[0]))[None]
    a, b, c = H[:, 0, 0], H[:, 0, 1], H[:, 0, 2]
    d, e, f = H[:, 1, 1], H[:, 1, 2], H[:, 2, 2]
    A = d * f - e * e
    B = c * e - b * f
    C = b * e - c * d
    det = a * A + b * B + c * C
    scale = np.abs(a * d * f) + 1e-300
    good = ok & (np.abs(det) > 1e-12 * scale)
    with np.errstate(all="ignore"):
        inv_det = np.where(good, 1.0 / np.where(good, det, 1.0), np.nan)
    out = np.empty(H.shape)
    out[:, 0, 0] = A * inv_det
    out[:, 0, 1] = out[:, 1, 0] = B * inv_det
    out[:, 0, 2] = out[:, 2, 0] = C * inv_det
    out[:, 1, 1] = (a * f - c * c) * inv_det
    out[:, 1, 2] = out[:, 2, 1] = (b * c - a * e) * inv_det
    out[:, 2, 2] = (a * d - b * b) * inv_det
    return out


def simulate_detections(reflectors_xy: ArrayLike, pose: ArrayLike, rng: np.random.Generator, *,
                        range_std_m: float, bearing_std_rad: float, max_range_m: float = 30.0,
                        min_range_m: float = 0.1, miss_prob: float = 0.0, n_false: int = 0,
                        visible: NDArray[np.bool_] | None = None,
                        ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """Synthetic detections of ``reflectors_xy`` from a known lidar ``pose``, for tests and benchmarks.

    Reflectors within range (and ``visible``, when given: e.g. a line-of-sight mask) are detected
    with probability ``1 - miss_prob``, with Gaussian range and bearing noise; ``n_false`` false
    returns are added at uniform ranges in ``[min_range, max_range]`` and uniform bearings.
    Returns ``(ranges, bearings, truth)`` where ``truth`` is the reflector index of each
    detection, or -1 for a false return; detections come in random order.
    """
    xy = np.asarray(reflectors_xy, float).reshape(-1, 2)
    p = np.asarray(pose, float)
    d = xy - p[:2]
    r = np.hypot(d[:, 0], d[:, 1])
    keep = (r >= min_range_m) & (r <= max_range_m)
    if visible is not None:
        keep &= visible
    keep &= rng.random(len(xy)) >= miss_prob
    idx = np.flatnonzero(keep)
    rr = r[idx] + rng.normal(0.0, range_std_m, len(idx))
    bb = np.arctan2(d[idx, 1], d[idx, 0]) - p[2] + rng.normal(0.0, bearing_std_rad, len(idx))
    fr = rng.uniform(min_range_m, max_range_m, n_false)
    fb = rng.uniform(-math.pi, math.pi, n_false)
    ranges = np.concatenate([rr, fr])
    bearings = _wrap(np.concatenate([bb, fb]))
    truth = np.concatenate([idx, np.full(n_false, -1)]).astype(np.int64)
    order = rng.permutation(len(ranges))
    return ranges[order], bearings[order], truth[order]
