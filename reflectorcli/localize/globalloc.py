"""Global localization: the lidar's pose from one scan and the layout alone (issue 25, part A).

Constellation matching, verified under the sensing rule:

1. **Pair table** (built once): every pair of layout reflectors closer than ``pair_max_m``,
   sorted by distance (``searchsorted`` finds the pairs of a given length).
2. **Anchors**: among the nearest detections (the most reliable ones), the pairs whose length
   the table holds least often; two or three pairs that share no detection, so a hypothesis that
   explains every detection but one false return is still proposed by one of them.
3. **Candidates**: each anchor against every table pair of its length (4 sigma + 1 cm), in
   both orientations, gives a rigid pose; with ``near`` only the poses inside the search region
   are kept.
4. **Ranking**, in chunks of :data:`_CHUNK` candidates: each projects the nearest
   ``check_count`` detections into the map, one at a time, and counts those landing within their
   gate of a reflector (a cell raster of reflector indices: no tree query per candidate); a
   candidate is dropped at its third unexplained one; the survivors within three of the best
   then count up to 48 detections at once. Contenders are merged into distinct hypotheses
   (0.25 m / 10 deg cells, the contract's distinctness).
5. **Verification**: distinct hypotheses, best-ranked first and a growing batch at a time, are
   refined by the :class:`~reflectorcli.localize.localizer.Localizer`'s association and
   weighted least squares (without its whole-fix chi-square refusal) and scored against the
   whole scan under the sensing rule (:func:`reflectorcli.geometry.visibility.visibility_reasons`:
   range, field of view, full hit, line of sight through obstacles, rule 5 occlusion)::

       LL = -chi2 / 2 + matched * ln(1 - p_miss) + missed * ln(p_miss) + false * ln(p_false)

   ``missed`` are the reflectors the rule says are visible from the hypothesis and that no
   detection matched (counted only for hypotheses still in the race); ``false`` the detections
   the hypothesis does not explain; ``p_miss`` is the caller's miss rate, floored at
   :data:`MISS_FLOOR`; ``ln p_false`` is :data:`FALSE_LOGP`. A contender explaining ``c`` of the
   ``k`` ranked detections scores at most ``(c + 1) ln(1 - p_miss) + (k - c - 1) ln p_false``;
   verification stops once that bound is :data:`MARGIN` below the best so far, or (a refusal,
   never an answer) as soon as two distinct hypotheses both explain the scan within the margin
   of each other, or after eight batches (then ambiguous).
6. **Decision**: the best hypothesis is answered only when it explains the scan (at least three
   detections matched, at most a quarter unexplained, no more reflectors missed than matched)
   and every distinct other hypothesis scores at least :data:`MARGIN` below it (log-likelihood
   ratio 5, about 150 : 1: with the default miss floor one reflector missed more, or one
   detection unexplained more, is enough; with a miss rate of 5 % it takes two misses).
   Otherwise ``reason = "ambiguous"`` with the look-alike poses in ``alike`` (best first), or
   ``"no_match"`` when nothing explains the scan, or ``"too_few"`` when the scan has fewer than
   three usable detections.

Known limit: the early refusal on two tied look-alikes can refuse a scan whose true pose, not yet
verified, would have won on misses alone (the look-alikes expect reflectors the scan lacks); on
the paper rule's periodic layouts that costs answers, never correctness.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from reflectorcli.geometry.angles import wrap_angle
from reflectorcli.geometry.visibility import LidarRule, Reflectors, visibility_reasons
from reflectorcli.localize.localizer import Localizer

if TYPE_CHECKING:  # pragma: no cover
    from reflectorcli.geometry.sight import ConvexParts
    from reflectorcli.model.layout import Layout
    from reflectorcli.model.topology import LidarParams, Topology

__all__ = ["GLOBAL_REASONS", "MARGIN", "MISS_FLOOR", "FALSE_LOGP", "DISTINCT_M", "DISTINCT_RAD",
           "GlobalResult", "Hypothesis", "GlobalLocalizer"]

#: refusal reasons of :attr:`GlobalResult.reason`
GLOBAL_REASONS = ("ambiguous", "no_match", "too_few")
#: log-likelihood ratio by which every distinct other hypothesis must be worse than the answer
MARGIN = 5.0
#: the miss probability never counts lower than this (a real lidar misses now and then)
MISS_FLOOR = 0.005
#: log-probability of one detection that no reflector explains (a false return)
FALSE_LOGP = -6.0
#: two hypotheses are distinct when farther apart than this (m) or their headings differ by more
DISTINCT_M = 0.25
DISTINCT_RAD = math.radians(10.0)

F = NDArray[np.float64]
I64 = NDArray[np.int64]
#: candidates ranked at once (bounds memory; a periodic layout is refused after the first chunk)
_CHUNK = 8192


@dataclass(frozen=True)
class Hypothesis:
    """One verified hypothesis: refined lidar pose, its log-likelihood and what it explains."""

    pose: tuple[float, float, float]
    loglik: float
    matched: int
    missed: int
    false: int
    chi2: float
    used: tuple[int, ...]
    cov: NDArray[np.float64] | None = None
    std_m: float | None = None


@dataclass(frozen=True)
class GlobalResult:
    """The answer of :meth:`GlobalLocalizer.localize`.

    ``pose`` is the lidar's ``(x, y, heading_rad)`` when ``ok``; ``alike`` the distinct look-alike
    poses, best first (on ``"ambiguous"``); ``hypotheses`` the verified ones, best first;
    ``score`` a few numbers that explain the decision (matched, missed, false, loglik, margin,
    candidates).
    """

    ok: bool
    pose: tuple[float, float, float] | None
    std_m: float | None
    cov: NDArray[np.float64] | None
    used: tuple[int, ...]
    reason: str | None
    alike: list[tuple[float, float, float]] = field(default_factory=list)
    score: dict[str, float] = field(default_factory=dict)
    hypotheses: list[Hypothesis] = field(default_factory=list)


class _Raster:
    """Reflector indices per square cell (each reflector in every cell its gate disc touches):
    nearest reflector within ``gate`` of many points at once, with a few gathers."""

    def __init__(self, xy: F, gate: float) -> None:
        self.xy = xy
        self.gate = float(gate)
        self.cell = max(4.0 * self.gate, 0.05)
        lo = xy.min(0) - 2 * self.cell if len(xy) else np.zeros(2)
        hi = xy.max(0) + 2 * self.cell if len(xy) else np.ones(2)
        self.lo = lo
        self.nx = int(math.ceil((hi[0] - lo[0]) / self.cell)) + 1
        self.ny = int(math.ceil((hi[1] - lo[1]) / self.cell)) + 1
        cells = []
        refl = []
        for ox in (-1.0, 1.0):
            for oy in (-1.0, 1.0):
                cx = np.floor((xy[:, 0] + ox * self.gate - lo[0]) / self.cell).astype(np.int64)
                cy = np.floor((xy[:, 1] + oy * self.gate - lo[1]) / self.cell).astype(np.int64)
                cells.append(cx * self.ny + cy)
                refl.append(np.arange(len(xy)))
        key = np.concatenate(cells)
        who = np.concatenate(refl)
        pair = np.unique(key * (len(xy) + 1) + who)  # one entry per (cell, reflector)
        key, who = pair // (len(xy) + 1), pair % (len(xy) + 1)
        order = np.argsort(key, kind="stable")
        key, who = key[order], who[order]
        start = np.searchsorted(key, key, "left")
        slot = np.arange(len(key)) - start
        self.slots = int(slot.max()) + 1 if len(slot) else 1
        n = len(xy)
        # empty slots point at an extra reflector at infinity: no masks in the lookup
        self.table = np.full((self.nx * self.ny, self.slots), n, np.int64)
        self.table[key, slot] = who
        self.px = np.concatenate([xy[:, 0], [np.inf]])
        self.py = np.concatenate([xy[:, 1], [np.inf]])
        self.inv = 1.0 / self.cell

    def nearest(self, x: F, y: F, gate: F) -> tuple[I64, F]:
        """Index of the nearest reflector within ``gate`` (<= the raster's gate) of each point,
        -1 where none; and its squared distance (inf where none). Points off the raster fall in
        its empty border cells."""
        cx = np.clip(((x - self.lo[0]) * self.inv).astype(np.int64), 0, self.nx - 1)
        cy = np.clip(((y - self.lo[1]) * self.inv).astype(np.int64), 0, self.ny - 1)
        key = cx * self.ny + cy
        g2 = gate * gate
        r = self.table[key, 0]
        dx, dy = self.px[r] - x, self.py[r] - y
        bd = dx * dx + dy * dy
        for s in range(1, self.slots):
            rs = self.table[key, s]
            dx, dy = self.px[rs] - x, self.py[rs] - y
            d2 = dx * dx + dy * dy
            closer = d2 < bd
            r = np.where(closer, rs, r)
            bd = np.where(closer, d2, bd)
        hit = bd <= g2
        best: I64 = np.where(hit, r, -1)
        return best, np.where(hit, bd, np.inf)


class GlobalLocalizer:
    """Global localization against a fixed set of reflectors (module docstring: the method).

    Parameters
    ----------
    reflectors_xy : array (R, 2)
        Reflector centres in the map frame.
    lidar : LidarParams, optional
        The lidar (noise, ranges, field of view, footprint); the keyword arguments override it.
    range_std_m, bearing_std_rad, max_range_m, min_range_m : float, optional
        The lidar's noise (1 sigma) and range limits.
    shapes : Reflectors, optional
        Reflector shapes for the sensing rule (default: cylinders of ``diameter_m``).
    obstacles : sequence of shapely polygons
        What blocks the line of sight (rule 4).
    ids : sequence of str, optional
        Reflector ids (:meth:`ids_of`).
    pair_max_m : float, optional
        Longest reflector pair in the table (default ``max(5, 3 x spacing)``, capped by range).
    """

    def __init__(self, reflectors_xy: ArrayLike, *, lidar: LidarParams | None = None,
                 range_std_m: float | None = None, bearing_std_rad: float | None = None,
                 max_range_m: float | None = None, min_range_m: float | None = None,
                 shapes: Reflectors | None = None, diameter_m: float = 0.08,
                 obstacles: Sequence[Any] = (), ids: Sequence[str] | None = None,
                 pair_max_m: float | None = None, anchor_count: int = 8, check_count: int = 10,
                 max_verify: int = 12) -> None:
        xy = np.ascontiguousarray(np.asarray(reflectors_xy, float).reshape(-1, 2))
        self.xy = xy
        self.ids: tuple[str, ...] | None = tuple(ids) if ids is not None else None
        rs = range_std_m if range_std_m is not None else (lidar.range_noise if lidar is not None else 0.01)
        bs = bearing_std_rad if bearing_std_rad is not None else (lidar.bearing_noise if lidar is not None
                                                                  else math.radians(0.1))
        self.range_std = max(float(rs), 1e-4)
        self.bearing_std = max(float(bs), 1e-5)
        over: dict[str, Any] = {}
        if max_range_m is not None:
            over["max_range"] = float(max_range_m)
        if min_range_m is not None:
            over["min_range"] = float(min_range_m)
        self.rule = LidarRule.from_lidar(lidar, **over) if lidar is not None else LidarRule(**over)
        self.max_range = float(self.rule.max_range)
        self.min_range = float(self.rule.min_range)
        self.shapes = shapes if shapes is not None else Reflectors.cylinders(xy, diameter_m)
        if len(self.shapes) != len(xy):
            raise ValueError(f"{len(self.shapes)} shapes for {len(xy)} reflectors")
        self.parts: ConvexParts | None = None
        if len(obstacles):
            from reflectorcli.geometry.sight import convex_parts

            self.parts = convex_parts(list(obstacles))
        self.loc = Localizer(xy, range_std_m=self.range_std, bearing_std_rad=self.bearing_std,
                             max_range_m=self.max_range, ids=ids)
        # no whole-fix chi-square refusal in the refinement: the chi-square enters the likelihood
        # (a hypothesis with biased residuals scores lower instead of vanishing)
        self.loc._chi2_table = np.full_like(self.loc._chi2_table, np.inf)
        self.spacing = self.loc.spacing
        self.tree = cKDTree(xy) if len(xy) else None
        self.anchor_count = int(anchor_count)
        self.check_count = int(check_count)
        self.max_verify = int(max_verify)
        pm = max(5.0, 3.0 * self.spacing) if pair_max_m is None else float(pair_max_m)
        self.pair_max = min(pm, self.max_range)
        # the largest gate the ranking uses: a third of the spacing, at most 0.15 m
        self.gate_max = float(min(0.3 * self.spacing, 0.15))
        if self.tree is not None and len(xy) >= 2:
            pr = self.tree.query_pairs(self.pair_max, output_type="ndarray").astype(np.int64)
        else:
            pr = np.zeros((0, 2), np.int64)
        d = np.hypot(*(xy[pr[:, 0]] - xy[pr[:, 1]]).T) if len(pr) else np.zeros(0)
        order = np.argsort(d, kind="stable")
        self.pair_d = d[order]
        self.pair_i = pr[order, 0]
        self.pair_j = pr[order, 1]
        self.raster = _Raster(xy, self.gate_max) if len(xy) else None

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_layout(cls, layout: Layout, lidar: LidarParams, *, topo: Topology | None = None,
                    **kw: Any) -> GlobalLocalizer:
        """Over a layout's reflectors with the map's lidar; with the map's topology ``topo`` the
        sensing rule also knows the reflectors' shapes and the obstacles."""
        if topo is not None:
            from reflectorcli.geometry.visibility import shapes_of

            kw.setdefault("shapes", shapes_of(topo, layout))
            kw.setdefault("obstacles", [o.polygon for o in topo.obstacles])
        kw.setdefault("diameter_m", float(layout.diameter))
        return cls(layout.xy, lidar=lidar, ids=layout.ids, **kw)

    def __len__(self) -> int:
        return len(self.xy)

    def ids_of(self, used: Sequence[int] | NDArray[np.int64]) -> list[str]:
        return self.loc.ids_of(np.asarray(used, np.int64))

    # ------------------------------------------------------------------ the sensing rule
    def visible_from(self, pose: Sequence[float], among: I64 | None = None, *, skip: I64 | None = None) -> I64:
        """Indices of the reflectors the sensing rule says the lidar at ``pose`` sees (rules 1-5);
        with ``among``, only those of these indices (the others still hide); ``skip`` leaves those
        indices out of the answer (fewer sight lines to test)."""
        if self.tree is None:
            return np.zeros(0, np.int64)
        x, y, h = float(pose[0]), float(pose[1]), float(pose[2])
        near = np.asarray(self.tree.query_ball_point((x, y), self.rule.reach + 1e-6), np.int64)
        if among is not None:
            near = np.intersect1d(near, among)
        if not len(near):
            return near
        near.sort()
        # rules 1-3 and 5 first; the line of sight (the costly one) only for what is left
        code = visibility_reasons((x, y), h, self.shapes, self.rule, targets=near)
        vis: I64 = near[code == 0]
        if skip is not None and len(skip):
            vis = np.setdiff1d(vis, skip)
        if self.parts is not None and len(vis):
            vis = vis[~self._blocked(np.array([x, y]), self.xy[vis])]
        return vis

    def _blocked(self, p: F, q: F) -> NDArray[np.bool_]:
        """Whether an obstacle crosses each sight line ``p -> q[i]`` (the parts keep their R-tree
        between scans, :attr:`ConvexParts.tree`)."""
        from reflectorcli.geometry.sight import sightline_blocked

        assert self.parts is not None
        return sightline_blocked(np.broadcast_to(p, q.shape), q, self.parts)

    # ------------------------------------------------------------------ one scan
    def localize(self, ranges_m: ArrayLike, bearings_rad: ArrayLike, *, miss_prob: float = 0.0,
                 near: tuple[float, float, float] | Sequence[float] | None = None,
                 radius_m: float | None = None, heading_tol_rad: float | None = None) -> GlobalResult:
        """The lidar's pose from one scan (``ranges_m``, ``bearings_rad`` CCW from the lidar's
        forward axis), or a refusal. With ``near = (x, y, heading)`` only hypotheses within
        ``radius_m`` (default 1 m) and ``heading_tol_rad`` (default 20 deg) of it are considered:
        the answer is then unique within that region."""
        r = np.asarray(ranges_m, float).ravel()
        b = np.asarray(bearings_rad, float).ravel()
        if r.shape != b.shape:
            raise ValueError(f"{len(r)} ranges but {len(b)} bearings")
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(r) & np.isfinite(b) & (r >= self.min_range) & (r <= self.max_range)
        idx = np.flatnonzero(valid)
        n = len(idx)
        if n < 3 or len(self.xy) < 3:
            return GlobalResult(False, None, None, None, (), "too_few", score={"detections": float(n)})
        idx = idx[np.argsort(r[idx], kind="stable")]
        rr, bb = r[idx], wrap_angle(b[idx])
        px, py = rr * np.cos(bb), rr * np.sin(bb)
        var = self.range_std**2 + (rr * self.bearing_std) ** 2
        pm = min(max(float(miss_prob), MISS_FLOOR), 0.5)
        region = None
        if near is not None:
            region = (float(near[0]), float(near[1]), float(near[2]),
                      1.0 if radius_m is None else float(radius_m),
                      math.radians(20.0) if heading_tol_rad is None else float(heading_tol_rad))
        pose = self._anchor_poses(px, py, var, region)
        if not len(pose):
            return GlobalResult(False, None, None, None, (), "no_match", score={"candidates": 0.0})
        # in chunks: on a periodic layout the first chunk already holds look-alikes that explain
        # the scan equally well, and the refusal needs no more
        pool_p, pool_c = [], []
        k_checked = 0
        for s0 in range(0, len(pose), _CHUNK):
            pc, cc, k_checked = self._rank(pose[s0: s0 + _CHUNK], px, py, var)
            pool_p.append(pc)
            pool_c.append(cc)
            if len(pose) > _CHUNK and s0 + _CHUNK < len(pose):
                pp, cp = np.concatenate(pool_p), np.concatenate(pool_c)
                # worth an early look only when two distinct candidates tie at the best count
                if len(cp) and int(cp.max()) >= 3 and _distinct_at_best(pp, cp) >= 2:
                    hyps, unbounded, n_distinct = self._verify(pp, cp, r, b, pm, k_checked)
                    res = self._decide(hyps, n, unbounded, n_distinct, len(pose))
                    if res.reason == "ambiguous":
                        return res
        pp, cp = np.concatenate(pool_p), np.concatenate(pool_c)
        if not len(cp) or int(cp.max()) < 3:
            return GlobalResult(False, None, None, None, (), "no_match", score={"candidates": float(len(pose))})
        hyps, unbounded, n_distinct = self._verify(pp, cp, r, b, pm, k_checked)
        return self._decide(hyps, n, unbounded, n_distinct, len(pose))

    # ------------------------------------------------------------------ internals
    def _anchor_poses(self, px: F, py: F, var: F, region: tuple[float, float, float, float, float] | None) -> F:
        """Candidate poses ``(C, 3)`` from the anchor pairs, rarest anchor first."""
        A = min(self.anchor_count, len(px))
        ia, ib = np.triu_indices(A, 1)
        dab = np.hypot(px[ia] - px[ib], py[ia] - py[ib])
        tol = 4.0 * np.sqrt(var[ia] + var[ib]) + 0.01
        lo = np.searchsorted(self.pair_d, dab - tol, "left")
        hi = np.searchsorted(self.pair_d, dab + tol, "right")
        cnt = np.where((dab >= 0.2) & (dab <= self.pair_max), hi - lo, 0)
        # anchors: the rarest pair lengths first, pairs sharing no detection with those taken
        anchors: list[int] = []
        usedd: set[int] = set()
        for k in np.lexsort((-dab, cnt)).tolist():
            if cnt[k] == 0 or int(ia[k]) in usedd or int(ib[k]) in usedd:
                continue
            anchors.append(k)
            usedd.update((int(ia[k]), int(ib[k])))
            if len(anchors) == 3:
                break
        poses = [np.zeros((0, 3))]
        for k in anchors:
            sl = slice(int(lo[k]), int(hi[k]))
            qi, qj = self.pair_i[sl], self.pair_j[sl]
            a, c = int(ia[k]), int(ib[k])
            # both orientations: a -> i, b -> j and a -> j, b -> i
            qa = np.concatenate([qi, qj])
            qb = np.concatenate([qj, qi])
            ax, ay = self.xy[qa, 0], self.xy[qa, 1]
            bx, by = self.xy[qb, 0], self.xy[qb, 1]
            th = np.arctan2(by - ay, bx - ax) - math.atan2(py[c] - py[a], px[c] - px[a])
            cs, sn = np.cos(th), np.sin(th)
            # the anchor's midpoint maps to the pair's midpoint (halves the position error)
            mx, my = 0.5 * (px[a] + px[c]), 0.5 * (py[a] + py[c])
            tx = 0.5 * (ax + bx) - (cs * mx - sn * my)
            ty = 0.5 * (ay + by) - (sn * mx + cs * my)
            p = np.stack([tx, ty, wrap_angle(th)], 1)
            if region is not None:
                x0, y0, h0, rad, htol = region
                keep = (np.hypot(tx - x0, ty - y0) <= rad) & (np.abs(wrap_angle(p[:, 2] - h0)) <= htol)
                p = p[keep]
            poses.append(p)
        return np.concatenate(poses)

    def _rank(self, pose: F, px: F, py: F, var: F) -> tuple[F, I64, int]:
        """The candidates still in the race, how many of the ranked detections each explains, and
        how many detections were ranked. A cascade over the nearest ``check_count`` detections
        (a candidate is dropped at its third unexplained one), then the rest (up to 48) at once
        for the survivors within three of the best."""
        A = min(self.anchor_count, len(px))
        # gate: the detection's noise plus the heading error a two-point pose leaves (~sigma/d)
        vmax = float(var[:A].max())
        g = np.minimum(4.0 * np.sqrt(var + (px**2 + py**2) * 2.0 * vmax + vmax) + 0.01, self.gate_max)
        assert self.raster is not None
        raster = self.raster
        K1 = min(self.check_count, len(px))
        alive = np.arange(len(pose))
        fails = np.zeros(len(pose), np.int64)
        cs, sn = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        for k in range(K1):
            if not len(alive):
                break
            c, s = cs[alive], sn[alive]
            mx = pose[alive, 0] + c * px[k] - s * py[k]
            my = pose[alive, 1] + s * px[k] + c * py[k]
            h, _ = raster.nearest(mx, my, np.full(len(alive), g[k]))
            fails[alive] += h < 0
            alive = alive[fails[alive] <= 2]
        count = K1 - fails[alive]
        pose = pose[alive]
        K2 = min(len(px), 48)
        if K2 > K1 and len(alive):
            keep = np.flatnonzero(count >= count.max() - 3)
            pose, count = pose[keep], count[keep]
            c, s = cs[alive[keep], None], sn[alive[keep], None]
            kx, ky = px[None, K1:K2], py[None, K1:K2]
            mx = pose[:, 0, None] + c * kx - s * ky
            my = pose[:, 1, None] + s * kx + c * ky
            h, _ = raster.nearest(mx, my, np.broadcast_to(g[None, K1:K2], mx.shape))
            count = count + (h >= 0).sum(1)
        out: I64 = count.astype(np.int64)
        return pose, out, max(K1, K2)

    def _verify(self, pose: F, count: I64, r: F, b: F, pm: float, k_checked: int,
                ) -> tuple[list[Hypothesis], bool, int]:
        """Distinct hypotheses, refined and scored, best first; whether some contender was left
        unverified without a bound proving it worse; and how many distinct contenders there were.

        Contenders are taken in order of their ranking count, a batch at a time. A contender that
        explains ``c`` of the ``k_checked`` ranked detections leaves at least ``k_checked - c - 1``
        of them unexplained (one of slack for the ranking's coarser pose), so its log-likelihood is
        at most ``(c + 1) ln(1 - p_miss) + (k_checked - c - 1) ln p_false``; once that bound is
        :data:`MARGIN` below the best hypothesis so far, no later contender can rival it.
        """
        order = np.lexsort((np.arange(len(count)), -count))
        # distinct contenders: the first (best-ranked) candidate of each 0.25 m x 10 deg cell
        qx = np.floor(pose[order, 0] / DISTINCT_M).astype(np.int64)
        qy = np.floor(pose[order, 1] / DISTINCT_M).astype(np.int64)
        qh = np.floor((pose[order, 2] + math.pi) / DISTINCT_RAD).astype(np.int64)
        key = (qx * 1_000_003 + qy) * 64 + qh
        _, first = np.unique(key, return_index=True)
        reps = order[np.sort(first)]
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(r) & np.isfinite(b) & (r >= self.min_range) & (r <= self.max_range)
        n_valid = int(valid.sum())
        lq, lf = math.log(1 - pm), FALSE_LOGP
        hyps: list[Hypothesis] = []
        pos, batch = 0, 4
        unbounded = False
        while pos < len(reps):
            good = [h for h in hyps if _explains(h, n_valid)]
            if good:
                c = int(count[reps[pos]])
                ub = (c + 1) * lq + max(k_checked - c - 1, 0) * lf
                if ub < good[0].loglik - MARGIN:
                    break
                # two distinct hypotheses that both explain the scan within the margin: refuse now
                if len(good) >= 2 and good[0].loglik - good[1].loglik < MARGIN and not _same(good[0].pose, good[1].pose):
                    unbounded = pos < len(reps)
                    break
            if pos >= self.max_verify * 8:
                unbounded = True
                break
            sel = reps[pos: pos + batch]
            pos += len(sel)
            batch = min(2 * batch, 4 * self.max_verify)
            floor = good[0].loglik - MARGIN if good else -math.inf
            hyps += self._score(pose[sel], r, b, count[sel], n_valid, pm, floor)
            hyps.sort(key=lambda h: -h.loglik)
            merged: list[Hypothesis] = []
            for h in hyps:  # hypotheses that refined onto the same pose: keep the better
                if not any(_same(h.pose, o.pose) for o in merged):
                    merged.append(h)
            hyps = merged
        return hyps, unbounded, len(reps)

    def _score(self, priors: F, r: F, b: F, count: I64, n_valid: int, pm: float,
               floor: float) -> list[Hypothesis]:
        """Refine candidate poses (association + weighted least squares) and score them under the
        sensing rule. The missed reflectors (the sensing rule's costly part) are only counted for
        hypotheses that could still score above ``floor`` without them."""
        S = len(priors)
        rr = np.broadcast_to(r[None, :], (S, len(r)))
        bb = np.broadcast_to(b[None, :], (S, len(b)))
        fb = self.loc.locate_batch(priors, rr, bb)
        lq, lm = math.log(1 - pm), math.log(pm)
        out: list[Hypothesis] = []
        for k in range(S):
            f = fb.fix(k)
            if not f.ok or len(f.used) < 2:
                # nothing refined: the raw candidate, scored by its ranking count alone, far down
                m = int(count[k])
                p0 = priors[k]
                ll = m * lq + (n_valid - m) * FALSE_LOGP - 50.0
                out.append(Hypothesis((float(p0[0]), float(p0[1]), float(p0[2])), ll, m, 0, n_valid - m,
                                      math.nan, ()))
                continue
            p = (float(f.x), float(f.y), float(wrap_angle(f.heading)))
            m = len(f.used)
            false = n_valid - m
            ll = -0.5 * f.chi2 + m * lq + false * FALSE_LOGP
            missed = -1  # not counted: the hypothesis is out of the race anyway
            if ll >= floor:
                missed = len(self.visible_from(p, skip=f.used))
                ll += missed * lm
            h = Hypothesis(p, ll, m, missed, false, float(f.chi2), tuple(int(u) for u in f.used),
                           f.cov.copy(), float(f.std_m))
            if _explains(h, n_valid):
                floor = max(floor, ll - MARGIN)
            out.append(h)
        return out

    def _decide(self, hyps: list[Hypothesis], n: int, unbounded: bool, n_distinct: int, n_cand: int) -> GlobalResult:
        score: dict[str, float] = {"candidates": float(n_cand), "distinct": float(n_distinct),
                                   "verified": float(len(hyps))}
        good = [h for h in hyps if _explains(h, n)]
        if not good:
            if hyps:
                h = hyps[0]
                score.update(matched=float(h.matched), missed=float(h.missed), false=float(h.false),
                             loglik=h.loglik)
            return GlobalResult(False, None, None, None, (), "no_match", score=score, hypotheses=hyps)
        best = good[0]
        score.update(matched=float(best.matched), missed=float(best.missed), false=float(best.false),
                     loglik=best.loglik)
        rivals = [h for h in hyps if h is not best and not _same(h.pose, best.pose)]
        margin = best.loglik - rivals[0].loglik if rivals else math.inf
        score["margin"] = margin
        if margin < MARGIN or unbounded or best is not hyps[0]:
            alike = [best.pose] + [h.pose for h in rivals if best.loglik - h.loglik < MARGIN]
            if len(alike) < 2:
                alike += [h.pose for h in rivals[:1]]
            return GlobalResult(False, None, None, None, (), "ambiguous", alike=alike, score=score, hypotheses=hyps)
        return GlobalResult(True, best.pose, best.std_m, best.cov, best.used, None, score=score, hypotheses=hyps)


def _distinct_at_best(pose: F, count: I64) -> int:
    """How many distinct (0.25 m x 10 deg cells) candidates reach the best count (up to 2)."""
    top = pose[count == count.max()]
    if len(top) < 2:
        return len(top)
    d = np.hypot(top[:, 0] - top[0, 0], top[:, 1] - top[0, 1])
    h = np.abs(wrap_angle(top[:, 2] - top[0, 2]))
    return 2 if bool(np.any((d > DISTINCT_M) | (h > DISTINCT_RAD))) else 1


def _same(p: tuple[float, float, float], q: tuple[float, float, float]) -> bool:
    return (math.hypot(p[0] - q[0], p[1] - q[1]) <= DISTINCT_M
            and abs(float(wrap_angle(p[2] - q[2]))) <= DISTINCT_RAD)


def _explains(h: Hypothesis, n: int) -> bool:
    """A hypothesis explains the scan: three or more detections matched, at most a quarter of
    them (or one) unexplained, and no more reflectors missed than matched."""
    return (h.matched >= 3 and math.isfinite(h.chi2) and h.false <= max(1, n // 4)
            and h.missed <= max(2, h.matched))


# ----------------------------------------------------------------------------- test and benchmark data


def road_poses(topo: Topology, step_m: float = 0.25) -> F:
    """Lidar poses ``(P, 3)`` on every road's centre line every ``step_m``, at the road's heading in
    both directions, the lidar ``mount_x`` ahead of the reference point (as ``check`` samples)."""
    out = []
    mount = float(topo.lidar.mount_x)
    for road in topo.roads:
        for seg in road.segments:
            L = seg.length
            if L <= 0:
                continue
            t = np.arange(0.0, L + 1e-9, step_m)
            ux, uy = seg.direction
            x = seg.a[0] + t * ux
            y = seg.a[1] + t * uy
            for sgn in (1.0, -1.0):
                h = math.atan2(sgn * uy, sgn * ux)
                out.append(np.stack([x + mount * math.cos(h), y + mount * math.sin(h), np.full(len(t), h)], 1))
    return np.concatenate(out) if out else np.zeros((0, 3))


def simulate_scan(gl: GlobalLocalizer, pose: Sequence[float], rng: np.random.Generator, *,
                  miss_prob: float = 0.0, n_false: int = 0) -> tuple[F, F, I64]:
    """A scan from ``pose`` under the sensing rule (the reflectors :meth:`GlobalLocalizer.visible_from`
    gives), with the localizer's noise, misses at ``miss_prob`` and ``n_false`` false returns at
    uniform bearings and ranges within the lidar's reach. Returns ``(ranges, bearings, truth)``."""
    vis = np.zeros(len(gl.xy), bool)
    vis[gl.visible_from(pose)] = True
    from reflectorcli.localize.localizer import simulate_detections

    return simulate_detections(gl.xy, pose, rng, range_std_m=gl.range_std, bearing_std_rad=gl.bearing_std,
                               max_range_m=gl.rule.reach, min_range_m=max(gl.min_range, 0.1),
                               miss_prob=miss_prob, n_false=n_false, visible=vis)


def topology_of(source: str | Any, layout: Layout) -> Topology | None:
    """The map behind a ``locate``/``scan`` reflector source (a map file, or a layout file naming
    its map), for the sensing rule's shapes and obstacles; None when there is none to read."""
    from pathlib import Path

    from reflectorcli.errors import InputError
    from reflectorcli.model.topology import load_map

    p = Path(source)
    try:
        head = p.read_text(encoding="utf-8", errors="replace")[:4096]
    except OSError:
        return None
    try:
        if "kind: reflectorcli/layout" not in head and "roads" in head:
            return load_map(p)
        if layout.map_path is not None:
            return load_map(layout.map_path)
    except InputError:
        return None
    return None
