"""The fewest reflectors that still pass the proof: a set multi-cover integer program.

Method (issue 14):

1. **Candidates**: every spot of the placement rule that the layout keeps (the paper's
   layout, extras included), plus the map's ``mounts:`` spots; ``keep:`` spots and the four
   corners of every charger or station node are forced in.
2. **Samples**: reference points every ``step`` metres along every road segment, in both
   directions. At each, the lidar sits ``mount_x`` ahead; the candidates it could see are
   found exactly along the segment (rules 1-4 of the visibility rule: range, field of view,
   full hit, line of sight).
3. **Cover**: ``min x_1 + ... + x_n`` with, per sample, at least ``min_ahead`` chosen
   candidates visible ahead and ``min_total`` in all; candidates closer than ``2 margin_m``
   exclude each other (the association margin is half the distance of two reflectors seen
   together). ``scipy.optimize.milp`` (HiGHS) solves it.
4. **Occlusion, lazily**: rule 5 (a nearer reflector hides a farther one) depends on which
   reflectors are built. The first cover ignores it, so its LP relaxation is a **valid lower
   bound** for every layout (a layout that passes sees at most what rules 1-4 allow). After each
   solve, the reflectors the chosen ones hide are struck from the rows of the samples where they
   are hidden (exact stretches, :func:`~reflectorcli.geometry.visibility.hidden_pieces` with the
   chosen set as hiders) and the cover is solved again, until the chosen set satisfies every
   sample under the full rule. A reflector visible when every candidate stands is never struck,
   so each round stays feasible whenever the all-candidates cover is.
5. **Verify and repair**: the exact ``check`` (intervals, not samples) is the verifier. A
   count gap between samples adds samples there; a geometry gap (position std above
   ``max_std_m``) adds samples there that need one more reflector in all, and so on, until
   ``check`` passes.

Deterministic: same map and settings, same layout (HiGHS runs single-threaded; rows are built
in a fixed order).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from reflectorcli.coverage import CoverageResult, check_coverage
from reflectorcli.errors import InputError, Issue
from reflectorcli.geometry.visibility import (
    LidarRule,
    Reflectors,
    Stretches,
    candidate_stretches,
    hidden_pieces,
    shapes_of,
    sight_shadows,
    subtract_stretches,
)
from reflectorcli.model.layout import MERGE_TOL, Layout
from reflectorcli.model.topology import Topology, fmt_num
from reflectorcli.model.vocab import Side
from reflectorcli.planning.placement import corner_spots, generate_layout

__all__ = ["Settings", "Uncovered", "OptimizeResult", "Candidates", "candidates_of", "optimize_layout",
           "optimize_unique", "PAPER_RULE_NOTE"]

Progress = Callable[[str, float], None]
F = NDArray[np.float64]
I64 = NDArray[np.int64]

_MAX_ROUNDS = 40
#: rounds of look-alike cuts at most (``--unique``)
_MAX_UNIQUE_ROUNDS = 60
#: look-alike pairs cut per ambiguous pose and round (its nearest look-alikes)
_CUTS_PER_POSE = 4
#: the note that says a time-limited result is only the paper rule's layout
PAPER_RULE_NOTE = "time limit reached before a sparser layout passed check"
#: a look-alike cut: candidates that break the pair alone, and counterpart pairs of which one must be built
Cut = tuple[I64, I64]
#: up to this many candidates the whole cover is solved again after each repair
_FULL_RESOLVE_MAX = 3000


@dataclass(frozen=True)
class Settings:
    """What the optimized layout must satisfy (the ``optimize`` options)."""

    min_ahead: int = 2
    min_total: int = 3
    max_std_m: float = 0.01
    margin_m: float = 0.15
    time_limit_s: float | None = None
    #: sample spacing of the cover (metres); default a quarter of the grid spacing, at most 0.25 m
    step_m: float | None = None
    #: also pass ``check --require-unique`` (issue 25): offset candidates and look-alike cuts
    unique: bool = False
    unique_step_m: float = 0.25
    unique_tol_m: float = 0.05

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"min_ahead": self.min_ahead, "min_total": self.min_total,
                               "max_std_m": self.max_std_m, "margin_m": self.margin_m,
                               "time_limit_s": self.time_limit_s, "step_m": self.step_m}
        if self.unique:
            out.update(unique=True, unique_step_m=self.unique_step_m, unique_tol_m=self.unique_tol_m)
        return out


@dataclass(frozen=True)
class Uncovered:
    """A stretch of road (reference points, travel order) that no layout from the candidates covers."""

    road: str
    direction: str
    start: tuple[float, float]
    end: tuple[float, float]
    reason: str  # "ahead" | "total"
    #: the most candidates visible there (under rules 1-4) against the number needed
    available: int
    needed: int

    def to_json(self) -> dict[str, Any]:
        return {"road": self.road, "direction": self.direction, "from": [_r(self.start[0]), _r(self.start[1])],
                "to": [_r(self.end[0]), _r(self.end[1])], "reason": self.reason, "available": self.available,
                "needed": self.needed}

    def explain(self) -> str:
        if self.reason == "ambiguous":
            return (f"road '{self.road}' ({self.direction}) from [{fmt_num(round(self.start[0], 3))}, "
                    f"{fmt_num(round(self.start[1], 3))}] to [{fmt_num(round(self.end[0], 3))}, "
                    f"{fmt_num(round(self.end[1], 3))}]: ambiguous, and no candidate breaks a look-alike there")
        what = "ahead" if self.reason == "ahead" else "in all"
        return (f"road '{self.road}' ({self.direction}) from [{fmt_num(round(self.start[0], 3))}, "
                f"{fmt_num(round(self.start[1], 3))}] to [{fmt_num(round(self.end[0], 3))}, "
                f"{fmt_num(round(self.end[1], 3))}]: at most {self.available} candidate(s) visible {what}, "
                f"{self.needed} needed")


def _r(v: float) -> float:
    return float(round(v, 6))


@dataclass(frozen=True, eq=False)
class Candidates:
    """Every place a reflector may go: ids, positions, shapes, and where each came from."""

    ids: tuple[str, ...]
    xy: F
    road: tuple[str | None, ...]
    node: tuple[str | None, ...]
    side: tuple[Side, ...]
    shapes: Reflectors
    forced: NDArray[np.bool_]
    #: "paper" (the placement rule), "extra" (the map's extras) or "mount"
    source: tuple[str, ...]
    paper: Layout
    #: the placement rule's corner spots and their node indices (for calibration nodes)
    corner_xy: F = field(default_factory=lambda: np.zeros((0, 2)))
    corner_node: I64 = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    node_names: dict[str, int] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def paper_count(self) -> int:
        return len(self.paper)


@dataclass(frozen=True, eq=False)
class OptimizeResult:
    """What ``optimize`` found. ``passed``: the layout passes ``check`` with the same settings."""

    layout: Layout
    check: CoverageResult
    passed: bool
    reflectors: int
    paper_rule: int
    candidates: int
    lower_bound: int
    lp_bound: float
    wall_time_s: float
    rounds: int
    time_limited: bool
    uncovered: tuple[Uncovered, ...]
    settings: Settings
    forced: int
    #: per road: fewest visible ahead (+, -) on the optimized layout (exact, from ``check``)
    min_ahead: tuple[tuple[str, tuple[int, int]], ...] = field(default=())
    notes: tuple[str, ...] = ()
    #: with ``--unique``: the uniqueness proof of the layout, the count without the requirement,
    #: and the ambiguous stretches no candidate set could make unique
    unique: Any = None
    reflectors_without_unique: int | None = None
    not_unique: tuple[Uncovered, ...] = ()
    #: a bound was proven (the LP relaxation finished, or the integer search's dual bound)
    bound_proven: bool = True

    @property
    def share(self) -> float:
        return self.reflectors / self.paper_rule if self.paper_rule else math.nan

    @property
    def gap(self) -> float:
        """How far above the lower bound the count may be, relative to the bound."""
        return (self.reflectors - self.lower_bound) / self.lower_bound if self.lower_bound else 0.0

    @property
    def only_paper_rule(self) -> bool:
        """The time limit left nothing sparser than the paper rule's own layout."""
        return any(n.startswith(PAPER_RULE_NOTE) for n in self.notes)

    def to_json_dict(self, layout_path: str | None = None) -> dict[str, Any]:
        out = {
            "pass": self.passed,
            "reflectors": self.reflectors,
            "paper_rule": self.paper_rule,
            "lower_bound": self.lower_bound if self.bound_proven else None,
            "wall_time_s": _r(self.wall_time_s),
            "layout": layout_path,
            "uncovered": [u.to_json() for u in self.uncovered],
            "lp_bound": _r(self.lp_bound),
            "candidates": self.candidates,
            "forced": self.forced,
            "rounds": self.rounds,
            "time_limited": self.time_limited,
            "settings": self.settings.to_json(),
            "roads": [{"road": r, "min_ahead": list(m)} for r, m in self.min_ahead],
            "gaps": [g.to_json() for g in self.check.gaps],
            "notes": list(self.notes),
        }
        if self.settings.unique:
            u = self.unique
            out.update({
                "unique": True,
                "reflectors_without_unique": self.reflectors_without_unique,
                "ambiguous_share": None if u is None else _r(u.share),
                "ambiguous_stretches": [] if u is None else [st.to_json() for st in u.stretches],
                "not_unique": [x.to_json() for x in self.not_unique],
            })
        return out

    def provenance(self) -> dict[str, Any]:
        return {"tool": "reflectorcli optimize", "map": self.layout.map_path, "map_name": self.layout.map_name,
                "settings": self.settings.to_json(),
                "lower_bound": self.lower_bound if self.bound_proven else None, "lp_bound": _r(self.lp_bound),
                "paper_rule": self.paper_rule, "candidates": self.candidates, "pass": self.passed,
                "time_limited": self.time_limited}


# ----------------------------------------------------------------------------- candidates


def _unique_id(ident: str, taken: set[str]) -> str:
    """``ident``, or ``ident.m1``, ``ident.m2``, ... when a rule spot (or an earlier mount spot)
    has it already: every layout written has unique ids."""
    out, k = ident, 0
    while out in taken:
        k += 1
        out = f"{ident}.m{k}"
    taken.add(out)
    return out


def candidates_of(topo: Topology, *, offsets: bool = False) -> Candidates:
    """The paper's layout plus the map's mount spots; ``keep`` and charger/station corners forced.
    ``offsets``: also the offset spots along the road edges (:func:`.unique.offset_spots`).

    Raises :class:`InputError` (located) for a ``keep`` spot that is no candidate, or a mount
    spot on top of a planned reflector of a different shape.
    """
    paper = generate_layout(topo)
    issues: list[Issue] = []
    ids = list(paper.ids)
    xy = [tuple(p) for p in paper.xy.tolist()]
    road = list(paper.road)
    node = list(paper.node)
    side = list(paper.side)
    source = ["extra" if s == "extra" else "paper" for s in paper.side]
    tree = cKDTree(paper.xy) if len(paper) else None
    corr = shapely.union_all(list(topo.corridors)) if topo.roads else None
    obst = topo.obstacle_union if topo.obstacles else None
    taken = set(ids)
    for sp in topo.mount_spots:
        if tree is not None and tree.query((sp.x, sp.y))[0] <= MERGE_TOL:
            continue  # already a candidate of the rule
        p = shapely.Point(sp.x, sp.y)
        if corr is not None and corr.contains(p) and not corr.boundary.intersects(p):
            continue  # inside a road: a reflector there would stand in the AGV's way
        if obst is not None and shapely.contains(obst, p) and not shapely.intersects(shapely.boundary(obst), p):
            continue  # inside the solid: no sight line reaches it
        ids.append(_unique_id(sp.id, taken))
        xy.append((sp.x, sp.y))
        road.append(None)
        node.append(None)
        side.append("mount")
        source.append("mount")
    if offsets:
        from reflectorcli.optimize.unique import offset_spots

        o_xy, o_road, o_side = offset_spots(topo, np.array(xy, dtype=float).reshape(-1, 2))
        taken = set(ids)
        for (ox, oy), orid, osd in zip(o_xy.tolist(), o_road, o_side):
            oid = f"U_{fmt_num(round(ox, 6))}_{fmt_num(round(oy, 6))}"
            if oid in taken:
                continue
            taken.add(oid)
            ids.append(oid)
            xy.append((ox, oy))
            road.append(orid)
            node.append(None)
            side.append(cast(Side, osd))
            source.append("offset")
    cxy = np.array(xy, dtype=float).reshape(-1, 2)
    cand_layout = Layout(paper.map_name, paper.diameter, paper.height, tuple(ids), cxy, tuple(road), tuple(node),
                         tuple(side), (), (), (), map_path=paper.map_path)
    shapes = shapes_of(topo, cand_layout)
    forced = np.zeros(len(ids), dtype=bool)
    ctree = cKDTree(cxy) if len(cxy) else None
    marked = topo.marked
    for ki, (kx, ky) in enumerate(topo.keep):
        if ctree is None:
            d, k = math.inf, 0
        else:
            qd, qk = ctree.query((kx, ky))
            d, k = float(qd), int(qk)
        if d > MERGE_TOL:
            msg = f"keep spot [{fmt_num(kx)}, {fmt_num(ky)}] is not a candidate spot"
            hint = None
            if ctree is not None:
                hint = (f"nearest candidate is {ids[int(k)]} at [{fmt_num(cxy[int(k)][0])}, "
                        f"{fmt_num(cxy[int(k)][1])}]; a kept reflector must be a spot of the rule, an extra or a mount")
            if marked is not None:
                issues.append(marked.issue(("keep", ki), msg, hint))
            else:
                issues.append(Issue(topo.source, 1, f"keep[{ki}]", msg, hint))
            continue
        forced[int(k)] = True
    if issues:
        raise InputError(issues)
    # calibration at rest: a charger or station node keeps all four corner reflectors
    spot_xy, _, spot_node, _ = corner_spots(topo)
    tagged = np.array([bool({"charger", "station"} & set(n.tags)) for n in topo.nodes], dtype=bool)
    if ctree is not None and tagged.any():
        sel = tagged[spot_node]
        sd, sk = ctree.query(spot_xy[sel])
        forced[np.asarray(sk)[np.asarray(sd) <= MERGE_TOL]] = True
    return Candidates(tuple(ids), cxy, tuple(road), tuple(node), tuple(side), shapes, forced, tuple(source), paper,
                      spot_xy, spot_node.astype(np.int64), dict(topo.node_index))


# ----------------------------------------------------------------------------- channels and samples


@dataclass(eq=False)
class _Channel:
    """One road segment in one travel direction: the lidar's line and what it may see."""

    road: int
    seg_offset: float  # arc length of the segment's start along its road
    a: F
    u: F
    length: float
    heading: int  # +1 / -1
    p0: F  # lidar line origin: reference point s maps to lidar t = s
    opt: Stretches  # rules 1-4 per candidate, t in [0, length]
    foot: F  # candidate foot-point parameter on the lidar line (all candidates)


@dataclass(eq=False)
class _Rows:
    """Sample-candidate pairs (struct of arrays) and each sample's demands."""

    chan: I64  # per sample
    s: F  # per sample: arc length on the segment
    need_ahead: I64
    need_total: I64
    pair_sample: I64
    pair_cand: I64
    pair_ahead: NDArray[np.bool_]
    alive: NDArray[np.bool_]


def _channels(topo: Topology, shapes: Reflectors, rule: LidarRule) -> list[_Channel]:
    m = float(topo.lidar.mount_x)
    obstacles = [o.polygon for o in topo.obstacles]
    tree = cKDTree(shapes.xy) if len(shapes) else None
    reach = float(rule.reach) if math.isfinite(rule.reach) else float(topo.lidar.max_range)
    out: list[_Channel] = []
    for ri, road in enumerate(topo.roads):
        off = 0.0
        for sg in road.segments:
            a = np.asarray(sg.a, dtype=float)
            b = np.asarray(sg.b, dtype=float)
            ln = float(np.hypot(*(b - a)))
            u = (b - a) / ln
            mid = (a + b) / 2
            idx = np.zeros(0, dtype=np.int64)
            if tree is not None:
                # within reach of the lidar's stretch (a capsule round the segment, not a disc)
                idx = np.array(sorted(tree.query_ball_point(mid, ln / 2 + abs(m) + reach + 1e-6)), dtype=np.int64)
                rel = shapes.xy[idx] - a
                t = np.clip(rel @ u, -abs(m), ln + abs(m))
                lat = rel - t[:, None] * u
                idx = idx[np.hypot(lat[:, 0], lat[:, 1]) <= reach + 1e-6]
            for heading in (1, -1):
                p0 = a + heading * m * u
                cand = candidate_stretches(p0, u, 0.0, ln, shapes, rule, heading, idx)
                if obstacles and len(cand):
                    sh = sight_shadows(p0, u, shapes, cand, obstacles)
                    if len(sh):
                        cand = subtract_stretches(cand, sh)
                foot = (shapes.xy - p0) @ u
                out.append(_Channel(ri, off, a, u, ln, heading, p0, cand, foot))
            off += ln
    return out


def _pairs(ch: _Channel, s: F) -> tuple[I64, I64, NDArray[np.bool_]]:
    """(sample index into ``s``, candidate, ahead) for every candidate visible under rules 1-4."""
    st = ch.opt
    if not len(st) or not len(s):
        z = np.zeros(0, dtype=np.int64)
        return z, z, np.zeros(0, dtype=bool)
    order = np.argsort(s, kind="stable")
    ss = s[order]
    lo = np.searchsorted(ss, st.t0, "left")
    hi = np.searchsorted(ss, st.t1, "right")
    cnt = hi - lo
    rep = np.repeat(np.arange(len(st)), cnt)
    pos = np.repeat(lo, cnt) + (np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt))
    samp = order[pos]
    cand = st.refl[rep]
    ahead = (ch.foot[cand] - s[samp]) * ch.heading > 1e-9
    # a candidate may have two pieces touching at its foot point: one pair per (sample, candidate)
    key = samp * (int(cand.max()) + 1 if len(cand) else 1) + cand
    _, first = np.unique(key, return_index=True)
    first.sort()
    return samp[first].astype(np.int64), cand[first].astype(np.int64), ahead[first]


def _hidden_pairs(ch: _Channel, s: F, samp: I64, cand: I64, shapes: Reflectors, rule: LidarRule,
                  hiders: I64) -> NDArray[np.bool_]:
    """Which (sample, candidate) pairs of the channel the ``hiders`` hide (rule 5), exactly."""
    out = np.zeros(len(samp), dtype=bool)
    if not len(samp) or not len(hiders) or not len(ch.opt):
        return out
    hid = hidden_pieces(ch.p0, ch.u, shapes, rule, ch.opt, hiders=hiders)
    if not len(hid):
        return out
    # pair (sample t, candidate j) is hidden when t lies in a hidden stretch of j. Stretches of
    # one j may overlap (several hiders): sorted by (j, t0), the running maximum of t1 within j
    # says whether any stretch starting at or before t still covers it
    order = np.lexsort((hid.t0, hid.refl))
    hr, h0, h1 = hid.refl[order], hid.t0[order], hid.t1[order]
    span = float(max(np.max(np.abs(h0)), np.max(np.abs(h1)), np.max(np.abs(s)))) * 2 + 10.0
    key0 = hr * span + h0
    run = np.maximum.accumulate(hr * span + h1)
    q = cand * span + s[samp]
    i = np.searchsorted(key0, q, "right") - 1
    ok = i >= 0
    ic = np.maximum(i, 0)
    out = ok & (hr[ic] == cand) & (run[ic] >= q)
    return np.asarray(out)


# ----------------------------------------------------------------------------- the cover


@dataclass(frozen=True)
class _Solve:
    x: NDArray[np.bool_] | None
    fun: float
    dual_bound: float
    status: int
    time_limited: bool


def _unique_rows(rows: _Rows, n_cand: int) -> tuple[list[tuple[NDArray[np.int64], int]], list[int]]:
    """Deduplicated constraint rows: (candidates, need) for ahead and total demands; and per
    row one sample it came from (the first)."""
    alive = rows.alive
    out: list[tuple[NDArray[np.int64], int]] = []
    origin: list[int] = []
    rng = np.random.default_rng(12345)  # hashing weights only; fixed, so rows come out in one order
    w1 = rng.integers(1, 2**62, size=n_cand, dtype=np.int64)
    w2 = rng.integers(1, 2**62, size=n_cand, dtype=np.int64)
    n_s = len(rows.s)
    for kind in ("ahead", "total"):
        need = rows.need_ahead if kind == "ahead" else rows.need_total
        sel = alive & (rows.pair_ahead if kind == "ahead" else True)
        ps, pc = rows.pair_sample[sel], rows.pair_cand[sel]
        with np.errstate(over="ignore"):
            h1 = np.zeros(n_s, dtype=np.int64)
            h2 = np.zeros(n_s, dtype=np.int64)
            np.add.at(h1, ps, w1[pc])
            np.add.at(h2, ps, w2[pc])
        cnt = np.bincount(ps, minlength=n_s)
        active = np.flatnonzero(need > 0)
        if not len(active):
            continue
        keys = np.stack([h1[active], h2[active], cnt[active]], axis=1)
        _, first, inv = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        inv = inv.reshape(-1)
        best_need = np.zeros(len(first), dtype=np.int64)
        np.maximum.at(best_need, inv, need[active])
        order = np.argsort(ps, kind="stable")
        ps_s, pc_s = ps[order], pc[order]
        starts = np.searchsorted(ps_s, np.arange(n_s + 1))
        for g in np.argsort(first, kind="stable"):
            smp = int(active[first[g]])
            out.append((pc_s[starts[smp]:starts[smp + 1]], int(best_need[g])))
            origin.append(smp)
    return out, origin


def _solve(rows: list[tuple[NDArray[np.int64], int]], n: int, forced: NDArray[np.bool_], usable: NDArray[np.bool_],
           conflicts: I64, *, integral: bool, time_limit: float | None, cuts: Sequence[Cut] = ()) -> _Solve:
    from scipy.optimize import Bounds, LinearConstraint, milp
    from scipy.sparse import csr_matrix

    # look-alike cuts (see .unique): one continuous z in [0, 1] per candidate pair (c, c') of any
    # cut's M, at most 1 only when exactly one of the two is built
    twins = np.unique(np.concatenate([m for _, m in cuts]), axis=0) if any(len(m) for _, m in cuts) else \
        np.zeros((0, 2), dtype=np.int64)
    n_z = len(twins)
    n_all = n + n_z
    indptr = [0]
    cols: list[NDArray[np.int64]] = []
    lb = []
    for c, need in rows:
        cols.append(c)
        indptr.append(indptr[-1] + len(c))
        lb.append(need)
    constraints = []
    if rows:
        col = np.concatenate(cols) if cols else np.zeros(0, dtype=np.int64)
        a = csr_matrix((np.ones(len(col)), col, np.array(indptr)), shape=(len(rows), n_all))
        constraints.append(LinearConstraint(a, np.array(lb, dtype=float), np.inf))
    if len(conflicts):
        nc = len(conflicts)
        b = csr_matrix((np.ones(2 * nc), conflicts.reshape(-1), np.arange(0, 2 * nc + 1, 2)), shape=(nc, n_all))
        constraints.append(LinearConstraint(b, -np.inf, 1.0))
    if cuts:
        c_cols: list[I64] = []
        c_ptr = [0]
        for d, m in cuts:
            zc = n + np.searchsorted(twins[:, 0] * (n + 1) + twins[:, 1], m[:, 0] * (n + 1) + m[:, 1]) if len(m) \
                else np.zeros(0, dtype=np.int64)
            row = np.concatenate([d, zc]).astype(np.int64)
            c_cols.append(row)
            c_ptr.append(c_ptr[-1] + len(row))
        cc = np.concatenate(c_cols)
        constraints.append(LinearConstraint(csr_matrix((np.ones(len(cc)), cc, np.array(c_ptr)),
                                                       shape=(len(cuts), n_all)), 1.0, np.inf))
    if n_z:
        zi = n + np.arange(n_z)
        # z - x_c - x_c' <= 0 and z + x_c + x_c' <= 2
        cols_z = np.stack([zi, twins[:, 0], twins[:, 1]], axis=1).reshape(-1)
        ptr = np.arange(0, 3 * n_z + 1, 3)
        constraints.append(LinearConstraint(csr_matrix((np.tile([1.0, -1.0, -1.0], n_z), cols_z, ptr),
                                                       shape=(n_z, n_all)), -np.inf, 0.0))
        constraints.append(LinearConstraint(csr_matrix((np.ones(3 * n_z), cols_z, ptr), shape=(n_z, n_all)),
                                            -np.inf, 2.0))
    opts: dict[str, Any] = {"disp": False, "presolve": True}
    if time_limit is not None:
        opts["time_limit"] = max(float(time_limit), 0.5)
    ub = np.concatenate([usable.astype(float), np.ones(n_z)])
    lo = np.concatenate([(forced & usable).astype(float), np.zeros(n_z)])
    cost = np.concatenate([np.ones(n), np.zeros(n_z)])
    integ = np.concatenate([np.ones(n) if integral else np.zeros(n), np.zeros(n_z)])
    res = milp(cost, integrality=integ.astype(np.int64), bounds=Bounds(lo, ub), constraints=constraints,
               options=cast(Any, opts))
    x = None
    if res.x is not None:
        x = res.x[:n] > 0.5 if integral else None
    dual = float(getattr(res, "mip_dual_bound", np.nan) or np.nan) if integral else float(res.fun or np.nan)
    limited = res.status == 1
    return _Solve(x, float(res.fun) if res.fun is not None else math.nan, dual, int(res.status), limited)


# ----------------------------------------------------------------------------- the loop


def optimize_layout(topo: Topology, settings: Settings = Settings(), *, progress: Progress | None = None,
                    log: Callable[[str], None] | None = None, started: float | None = None,
                    start_ids: Sequence[str] | None = None) -> OptimizeResult:
    """The fewest reflectors from the candidates of ``topo`` that pass ``check`` (see the module doc).

    ``start_ids``: on maps solved by repair (over 3,000 candidates), start from these chosen
    candidates instead of solving the first cover (``optimize --unique`` starts from the plain
    optimum and repairs it).

    ``started``: the ``time.perf_counter()`` the time limit counts from (default: now), e.g. the
    command's start, so that loading the map counts too. With ``settings.unique`` the result also
    passes ``check --require-unique`` (see :func:`optimize_unique`, which also reports the count
    without the requirement).
    """
    t_start = time.perf_counter() if started is None else float(started)
    report = progress or (lambda stage, frac: None)
    sink = log or (lambda text: None)

    def say(text: str) -> None:
        sink(f"[{time.perf_counter() - t_start:6.1f} s] {text}")
    deadline = None if settings.time_limit_s is None else t_start + float(settings.time_limit_s)

    def remaining() -> float | None:
        return None if deadline is None else deadline - time.perf_counter()

    report("candidates", 0.0)
    cands = candidates_of(topo, offsets=settings.unique)
    n = len(cands)
    shapes = cands.shapes
    rule = LidarRule.from_lidar(topo.lidar)
    spacing = topo.lattice.spacing
    # large maps sample more coarsely (the verifier adds samples wherever a gap slips through)
    step = (float(settings.step_m) if settings.step_m else
            min(0.25, spacing / 4.0) if n <= _FULL_RESOLVE_MAX else min(0.5, spacing / 2.0))
    def fallback(stage: str) -> OptimizeResult:
        say(f"time limit reached during {stage}: the paper rule's layout")
        report("check", 0.9)
        return _paper_fallback(topo, cands, settings, t_start, stage)

    def out_of_time() -> bool:
        rem = remaining()
        return rem is not None and rem <= 0

    if out_of_time():
        return fallback("loading the map and the candidates")
    report("visibility", 0.05)
    chans = _channels(topo, shapes, rule)
    if out_of_time():
        return fallback("the candidates' visibility along the roads")
    say(f"{n} candidates ({cands.paper_count} of the paper rule, {int(cands.forced.sum())} forced), "
        f"{len(chans)} road channels")

    # the budget (reflectorcli.model.budget): samples and sample-candidate pairs, counted from the
    # channels' visible stretches before any pair is made
    from reflectorcli.model import budget

    where = topo.marked
    n_samples = sum(max(math.ceil(ch.length / step - 1e-9), 1) + 1.0 for ch in chans)
    n_pairs = sum(float(np.sum((ch.opt.t1 - ch.opt.t0) / step + 1.0)) for ch in chans if len(ch.opt))
    for key, count in (("road samples", n_samples), ("sight pairs", n_pairs)):
        if where is not None:
            budget.refuse(where, ("roads",), key, count)
        else:
            budget.refuse_at(topo.source, 1, "roads", key, count)
    # samples: every `step` along each segment, ends included
    chan_l: list[I64] = []
    s_l: list[F] = []
    for ci, ch in enumerate(chans):
        k = max(int(math.ceil(ch.length / step - 1e-9)), 1)
        s = np.linspace(0.0, ch.length, k + 1)
        chan_l.append(np.full(len(s), ci, dtype=np.int64))
        s_l.append(s)
    rows = _build_rows(chans, np.concatenate(chan_l), np.concatenate(s_l), settings.min_ahead, settings.min_total)

    # association margin: candidates closer than 2 margin_m may not both be built
    conflicts = np.zeros((0, 2), dtype=np.int64)
    if n > 1 and settings.margin_m > 0:
        conflicts = cKDTree(cands.xy).query_pairs(2 * settings.margin_m - 1e-9, output_type="ndarray")
        conflicts = conflicts[np.lexsort((conflicts[:, 1], conflicts[:, 0]))].astype(np.int64)
        both = cands.forced[conflicts[:, 0]] & cands.forced[conflicts[:, 1]]
        conflicts = conflicts[~both]
    usable = np.ones(n, dtype=bool)

    # what no layout can cover: rows with fewer candidates than needed under rules 1-4
    uncovered = _uncovered(topo, chans, rows)
    if uncovered:
        say(f"{len(uncovered)} stretch(es) no layout from the candidates can cover")
        _drop_uncoverable(rows)

    if out_of_time():
        return fallback("the cover's rows")
    report("bound", 0.15)
    urows, _ = _unique_rows(rows, n)
    say(f"{len(rows.s)} samples, {len(urows)} distinct cover rows")
    lp_limit = remaining()
    if start_ids is not None and n > _FULL_RESOLVE_MAX and lp_limit is not None:
        lp_limit = 0.1 * lp_limit  # starting from a layout: the bound must not eat the repair's time
    lp = _solve(urows, n, cands.forced, usable, conflicts, integral=False, time_limit=lp_limit)
    # a time-limited LP gives no bound (its objective is not yet optimal)
    lp_bound = lp.fun if lp.status == 0 and math.isfinite(lp.fun) else 0.0
    lower = int(math.ceil(lp_bound - 1e-6))
    say(f"LP relaxation bound {lp_bound:.2f} -> at least {lower} reflectors")

    chosen: NDArray[np.bool_] | None = None
    if start_ids is not None and n > _FULL_RESOLVE_MAX:
        index = {cid: k for k, cid in enumerate(cands.ids)}
        chosen = cands.forced.copy()
        chosen[[index[i] for i in start_ids if i in index]] = True
        say(f"starting from {int(chosen.sum())} reflectors (the plain optimum), repairing")
    time_limited = False
    notes: list[str] = []
    res_check: CoverageResult | None = None
    best_pass: tuple[NDArray[np.bool_], CoverageResult] | None = None
    # small maps: solve the whole cover again after every repair (best counts); large ones: keep
    # what is chosen and add only what the short samples need, then prune (seconds, not minutes)
    full = n <= _FULL_RESOLVE_MAX
    rounds = 0
    # --unique: covering rows that break look-alike pairs (need 1 each), the pairs they came from
    cuts: list[Cut] = []
    cut_of: dict[tuple[int, int], int] = {}
    stuck: set[tuple[int, int]] = set()
    uniq: Any = None
    uniq_chosen: NDArray[np.bool_] | None = None
    cviews: Any = None
    max_rounds = _MAX_ROUNDS + (_MAX_UNIQUE_ROUNDS if settings.unique else 0)
    for rounds in range(1, max_rounds + 1):
        report(f"cover round {rounds}", min(0.2 + 0.02 * rounds, 0.9))
        rem = remaining()
        if rem is not None and rem <= 0 and chosen is not None:
            time_limited = True
            full = False  # out of time: keep what is chosen and repair (seconds, no full solve)
        if chosen is None or full:
            urows, _ = _unique_rows(rows, n)
            sol = _solve(urows, n, cands.forced, usable, conflicts, integral=True, time_limit=rem, cuts=cuts)
            if sol.x is None:
                if chosen is None:
                    notes.append("no cover found within the time limit" if sol.time_limited else
                                 "the cover is infeasible")
                    time_limited = sol.time_limited
                    break
                notes.append("the full cover could not be solved again; repairing the last layout instead")
                full = False
                continue
            if sol.time_limited:
                time_limited = True
            if rounds == 1 and math.isfinite(sol.dual_bound):
                # round 1 ignores occlusion: its dual bound bounds every layout from below, too
                # (valid also when the time limit stopped the search)
                lower = max(lower, int(math.ceil(sol.dual_bound - 1e-6)))
            chosen = sol.x
            say(f"round {rounds}: {int(chosen.sum())} reflectors" + (" (time limit: best so far)"
                                                                     if sol.time_limited else ""))
        # occlusion: strike what the chosen set hides, at every sample; add what the short ones need
        for _ in range(_MAX_ROUNDS):
            idx = np.flatnonzero(chosen)
            struck = _strike_hidden(chans, rows, shapes, rule, idx)
            if not _short(rows, chosen):
                break
            if full:
                break
            before = int(chosen.sum())
            grown = _repair(rows, chosen, cands.forced, usable, conflicts, n, cuts)
            if grown is None:
                notes.append("a stretch lost its last candidates to occlusion; kept the last layout")
                break
            chosen = grown
            say(f"  {struck} pairs hidden by the chosen reflectors; repair adds {int(chosen.sum()) - before}")
        if _short(rows, chosen):
            if full:
                say(f"  {struck} visibility pairs hidden by the chosen reflectors; solving again")
                continue
            break
        if not full:
            before = int(chosen.sum())
            chosen = _prune(rows, chosen, cands.forced, cuts)
            if int(chosen.sum()) < before:
                say(f"  prune drops {before - int(chosen.sum())} redundant reflector(s)")
        # the exact check as verifier
        layout = _layout_of(cands, chosen)
        res_check = check_coverage(topo, layout, max_std_m=settings.max_std_m)
        if res_check.passed and _extra_counts_ok(rows, chosen, settings):
            if not settings.unique:
                best_pass = (chosen, res_check)
                break
            from reflectorcli.coverage.unique import check_unique

            uniq = check_unique(topo, res_check, layout.xy, step=settings.unique_step_m, tol=settings.unique_tol_m)
            uniq_chosen = chosen.copy()
            best_pass = (chosen, res_check)
            if uniq.unique:
                say(f"  unique: no look-alike among {len(uniq.poses)} road poses")
                break
            if cviews is None:
                from reflectorcli.optimize.unique import candidate_views

                cviews = candidate_views(topo, shapes, uniq.poses)
            n_new = _add_cuts(uniq, cviews, chosen, cuts, cut_of, stuck, settings.unique_tol_m)
            say(f"  unique: {100 * uniq.share:.1f} % of road poses ambiguous; {n_new} cut(s) added, "
                f"{len(cuts)} in all" + (f", {len(stuck)} pair(s) no single candidate breaks" if stuck else ""))
            rem = remaining()
            if not n_new or (rem is not None and rem <= 0):
                if rem is not None and rem <= 0:
                    time_limited = True
                break
            best_pass = None
            if not full:
                grown = _repair(rows, chosen, cands.forced, usable, conflicts, n, cuts, time_limit=remaining())
                if grown is None:
                    notes.append("the look-alike cuts could not be met (or not in time); kept the last layout")
                    best_pass = (chosen, res_check)
                    break
                chosen = grown
            continue
        added = _add_gap_samples(topo, chans, rows, res_check, settings, step, shapes, rule, np.flatnonzero(chosen))
        say(f"  check: {len(res_check.gaps)} gap(s); {added} sample(s) added")
        if not added:
            break
        rem = remaining()
        if rem is not None and rem <= 0:
            time_limited = True
            full = False  # out of time: repairs only, they take seconds
    if chosen is None:
        chosen = cands.forced.copy()
    if best_pass is not None:
        chosen, res_check = best_pass
    elif time_limited:
        # out of time before a sparser layout passed: the best found so far that passes is the
        # paper rule's own layout (with the kept spots)
        dense = chosen | cands.forced | np.array([src in ("paper", "extra") for src in cands.source], dtype=bool)
        dense_check = check_coverage(topo, _layout_of(cands, dense), max_std_m=settings.max_std_m)
        if dense_check.passed:
            chosen, res_check = dense, dense_check
            notes.append(f"{PAPER_RULE_NOTE}: this is the paper rule's "
                         "layout (plus what was chosen); run longer for a sparse one")
    layout = _layout_of(cands, chosen)
    if res_check is None or (best_pass is None and res_check.reflectors != int(chosen.sum())):
        res_check = check_coverage(topo, layout, max_std_m=settings.max_std_m)
    passed = bool(res_check.passed and _extra_counts_ok(rows, chosen, settings) and not uncovered)
    not_unique: tuple[Uncovered, ...] = ()
    if settings.unique:
        from reflectorcli.coverage.unique import check_unique, with_ambiguous_gaps

        if uniq is None or uniq_chosen is None or not np.array_equal(uniq_chosen, chosen):
            uniq = check_unique(topo, res_check, layout.xy, step=settings.unique_step_m, tol=settings.unique_tol_m)
        res_check = with_ambiguous_gaps(topo, res_check, uniq)
        passed = passed and uniq.unique
        not_unique = _not_unique(uniq, stuck)
    mins = tuple((r.road, r.min_ahead) for r in res_check.roads)
    report("done", 1.0)
    bound_proven = lp.status == 0 or lower > 0
    return OptimizeResult(layout, res_check, passed, int(chosen.sum()), cands.paper_count, n, max(lower, 0),
                          float(lp_bound), time.perf_counter() - t_start, rounds, time_limited, uncovered, settings,
                          int(cands.forced.sum()), mins, tuple(notes), uniq, None, not_unique, bound_proven)


def optimize_unique(topo: Topology, settings: Settings, *, progress: Progress | None = None,
                    log: Callable[[str], None] | None = None, started: float | None = None) -> OptimizeResult:
    """``optimize --unique``: first the fewest reflectors without the requirement (what ``optimize``
    gives), then with it (offset candidates and look-alike cuts); the second result, carrying the
    first's count as ``reflectors_without_unique``. The time limit covers both."""
    from dataclasses import replace

    t0 = time.perf_counter() if started is None else float(started)
    base = optimize_layout(topo, replace(settings, unique=False), progress=progress, log=log, started=t0)
    # large maps (repair mode) start from the plain optimum: the cuts then add what breaks the
    # look-alikes instead of a cover solved again over four times the candidates
    res = optimize_layout(topo, replace(settings, unique=True), progress=progress, log=log, started=t0,
                          start_ids=base.layout.ids if base.passed and not base.only_paper_rule else None)
    return replace(res, reflectors_without_unique=base.reflectors, wall_time_s=time.perf_counter() - t0,
                   notes=tuple(dict.fromkeys((*base.notes, *res.notes))))


def _cut_met(cut: Cut, chosen: NDArray[np.bool_]) -> bool:
    d, m = cut
    return bool(chosen[d].any() or (len(m) and bool((chosen[m[:, 0]] != chosen[m[:, 1]]).any())))


def _add_cuts(uniq: Any, cviews: Any, chosen: NDArray[np.bool_], cuts: list[Cut], cut_of: dict[tuple[int, int], int],
              stuck: set[tuple[int, int]], tol: float) -> int:
    """Rows that break the proof's look-alike pairs (see :mod:`.unique`); returns how many are new
    or narrowed."""
    from reflectorcli.optimize.unique import cut_rows

    pairs = uniq.alike_pairs(_CUTS_PER_POSE)
    fresh = [(int(p), int(q)) for p, q in pairs.tolist() if (int(p), int(q)) not in stuck]
    new_pairs = np.array([pq for pq in fresh if pq not in cut_of], dtype=np.int64).reshape(-1, 2)
    added = 0
    seen_rows: dict[bytes, int] = {c[0].tobytes() + b"|" + c[1].tobytes(): k for k, c in enumerate(cuts)}
    for pq, cut in zip(map(tuple, new_pairs.tolist()), cut_rows(cviews, new_pairs, tol)):
        key_pq = (int(pq[0]), int(pq[1]))
        if not len(cut[0]) and not len(cut[1]):
            stuck.add(key_pq)
            continue
        key = cut[0].tobytes() + b"|" + cut[1].tobytes()
        if key in seen_rows:
            cut_of[key_pq] = seen_rows[key]
            continue
        seen_rows[key] = cut_of[key_pq] = len(cuts)
        cuts.append(cut)
        added += 1
    # a pair cut before is still alike: what was built for it did not break it (rule 5 hid it):
    # strike the breakers built from its row
    for pq in fresh:
        k = cut_of.get(pq)
        if k is None or not _cut_met(cuts[k], chosen):
            continue
        d, m = cuts[k]
        d2 = d[~chosen[d]]
        m2 = m[chosen[m[:, 0]] == chosen[m[:, 1]]] if len(m) else m
        if not len(d2) and not len(m2):
            stuck.add(pq)
            continue
        cuts[k] = (d2, m2)
        added += 1
    return added


def _paper_fallback(topo: Topology, cands: Candidates, settings: Settings, t_start: float,
                    stage: str) -> OptimizeResult:
    """Out of time before any cover was solved: the paper rule's layout (with the kept spots),
    checked; no bound is proven."""
    dense = cands.forced | np.array([src in ("paper", "extra") for src in cands.source], dtype=bool)
    layout = _layout_of(cands, dense)
    res_check = check_coverage(topo, layout, max_std_m=settings.max_std_m)
    notes = [f"{PAPER_RULE_NOTE}: this is the paper rule's layout; the time limit ran out during {stage}, "
             "before any cover was solved (run longer for a sparse one)"]
    uniq = None
    passed = bool(res_check.passed and settings.min_ahead <= 2 and settings.min_total <= 3)
    if settings.min_ahead > 2 or settings.min_total > 3:
        notes.append("--min-ahead / --min-total above check's 2 / 3 were not verified")
    if settings.unique:
        from reflectorcli.coverage.unique import check_unique, with_ambiguous_gaps

        uniq = check_unique(topo, res_check, layout.xy, step=settings.unique_step_m, tol=settings.unique_tol_m)
        res_check = with_ambiguous_gaps(topo, res_check, uniq)
        passed = passed and uniq.unique
    mins = tuple((r.road, r.min_ahead) for r in res_check.roads)
    return OptimizeResult(layout, res_check, passed, int(dense.sum()), cands.paper_count, len(cands), 0, 0.0,
                          time.perf_counter() - t_start, 0, True, (), settings, int(cands.forced.sum()), mins,
                          tuple(notes), uniq, None, (), False)


def _not_unique(uniq: Any, stuck: set[tuple[int, int]]) -> tuple[Uncovered, ...]:
    """The ambiguous stretches holding a pose of a pair no single candidate breaks."""
    if not stuck or uniq is None:
        return ()
    bad = np.zeros(len(uniq.poses), dtype=bool)
    for p, q in stuck:
        if uniq.ambiguous[p]:
            bad[p] = True
        if uniq.ambiguous[q]:
            bad[q] = True
    out: list[Uncovered] = []
    poses = uniq.poses
    for st in uniq.stretches:
        ri = uniq.road_ids.index(st.road)
        sign = 1 if st.direction == "+" else -1
        lo, hi = sorted((st.s_start, st.s_end))
        sel = (poses.road == ri) & (poses.direction == sign) & (poses.s >= lo - 1e-9) & (poses.s <= hi + 1e-9)
        if bad[sel].any():
            out.append(Uncovered(st.road, st.direction, st.start, st.end, "ambiguous", 0, 1))
    return tuple(out)


def _counts(rows: _Rows, chosen: NDArray[np.bool_]) -> tuple[I64, I64]:
    ok = rows.alive & chosen[rows.pair_cand]
    n_s = len(rows.s)
    return (np.bincount(rows.pair_sample[ok & rows.pair_ahead], minlength=n_s),
            np.bincount(rows.pair_sample[ok], minlength=n_s))


def _repair(rows: _Rows, chosen: NDArray[np.bool_], forced: NDArray[np.bool_], usable: NDArray[np.bool_],
            conflicts: I64, n: int, cuts: Sequence[Cut] = (), time_limit: float | None = None
            ) -> NDArray[np.bool_] | None:
    """The fewest candidates to add so that every short sample meets its demands (chosen kept)."""
    ahd, tot = _counts(rows, chosen)
    short = (ahd < rows.need_ahead) | (tot < rows.need_total)
    sub = _Rows(rows.chan, rows.s, np.where(short, rows.need_ahead, 0), np.where(short, rows.need_total, 0),
                rows.pair_sample, rows.pair_cand, rows.pair_ahead, rows.alive)
    urows, _ = _unique_rows(sub, n)
    # conflicts with a chosen reflector rule a candidate out
    use = usable.copy()
    if len(conflicts):
        ci, cj = conflicts[:, 0], conflicts[:, 1]
        use[cj[chosen[ci]]] = False
        use[ci[chosen[cj]]] = False
    use |= chosen
    open_cuts = [c for c in cuts if not _cut_met(c, chosen)]
    sol = _solve(urows, n, forced | chosen, use, conflicts, integral=True, time_limit=time_limit, cuts=open_cuts)
    if sol.x is None:
        return None
    return sol.x | chosen


def _prune(rows: _Rows, chosen: NDArray[np.bool_], forced: NDArray[np.bool_],
           cuts: Sequence[Cut] = ()) -> NDArray[np.bool_]:
    """Drop chosen reflectors no sample needs (fewest-seen first) and no look-alike cut needs.
    Sound: a reflector fewer hides nothing more, so every pair still alive stays visible."""
    chosen = chosen.copy()
    cuts_of: dict[int, list[int]] = {}
    for k, (d, m) in enumerate(cuts):
        for j in np.unique(np.concatenate([d, m.reshape(-1)])).tolist():
            cuts_of.setdefault(int(j), []).append(k)
    ahd, tot = _counts(rows, chosen)
    slack_a = ahd - rows.need_ahead
    slack_t = tot - rows.need_total
    ok = rows.alive & chosen[rows.pair_cand]
    ps, pc, pa = rows.pair_sample[ok], rows.pair_cand[ok], rows.pair_ahead[ok]
    order = np.argsort(pc, kind="stable")
    ps, pc, pa = ps[order], pc[order], pa[order]
    starts = np.searchsorted(pc, np.arange(len(chosen) + 1))
    seen = np.diff(starts)
    for j in np.lexsort((np.arange(len(chosen)), seen)):
        if not chosen[j] or forced[j]:
            continue
        a, b = starts[j], starts[j + 1]
        smp = ps[a:b]
        ah = pa[a:b]
        if np.all(slack_t[smp] >= 1) and np.all(slack_a[smp[ah]] >= 1):
            mine = cuts_of.get(int(j), ())
            if mine:
                chosen[j] = False
                still = all(_cut_met(cuts[k], chosen) for k in mine)
                chosen[j] = True
                if not still:
                    continue
            chosen[j] = False
            np.subtract.at(slack_t, smp, 1)
            np.subtract.at(slack_a, smp[ah], 1)
    return chosen


def _build_rows(chans: Sequence[_Channel], chan: I64, s: F, need_a: int, need_t: int) -> _Rows:
    ps_l, pc_l, pa_l = [], [], []
    base = 0
    order = np.argsort(chan, kind="stable")
    chan, s = chan[order], s[order]
    starts = np.searchsorted(chan, np.arange(len(chans) + 1))
    for ci, ch in enumerate(chans):
        a, b = starts[ci], starts[ci + 1]
        if b <= a:
            continue
        samp, cand, ahead = _pairs(ch, s[a:b])
        ps_l.append(samp + a)
        pc_l.append(cand)
        pa_l.append(ahead)
    del base
    ps = np.concatenate(ps_l) if ps_l else np.zeros(0, dtype=np.int64)
    pc = np.concatenate(pc_l) if pc_l else np.zeros(0, dtype=np.int64)
    pa = np.concatenate(pa_l) if pa_l else np.zeros(0, dtype=bool)
    return _Rows(chan, s, np.full(len(s), need_a, dtype=np.int64), np.full(len(s), need_t, dtype=np.int64),
                 ps, pc, pa, np.ones(len(ps), dtype=bool))


def _append_rows(rows: _Rows, chans: Sequence[_Channel], chan: I64, s: F, need_a: I64, need_t: I64,
                 hiders: I64, shapes: Reflectors, rule: LidarRule) -> None:
    new = _build_rows(chans, chan, s, 0, 0)
    # _build_rows sorts by channel; the demands follow that order
    order = np.argsort(chan, kind="stable")
    new.need_ahead = need_a[order]
    new.need_total = need_t[order]
    # pairs already hidden by the chosen set start struck
    for ci in np.unique(new.chan):
        sel = np.flatnonzero(new.chan[new.pair_sample] == ci)
        if len(sel):
            hid = _hidden_pairs(chans[int(ci)], new.s, new.pair_sample[sel], new.pair_cand[sel], shapes, rule, hiders)
            new.alive[sel[hid]] = False
    off = len(rows.s)
    rows.chan = np.concatenate([rows.chan, new.chan])
    rows.s = np.concatenate([rows.s, new.s])
    rows.need_ahead = np.concatenate([rows.need_ahead, new.need_ahead])
    rows.need_total = np.concatenate([rows.need_total, new.need_total])
    rows.pair_sample = np.concatenate([rows.pair_sample, new.pair_sample + off])
    rows.pair_cand = np.concatenate([rows.pair_cand, new.pair_cand])
    rows.pair_ahead = np.concatenate([rows.pair_ahead, new.pair_ahead])
    rows.alive = np.concatenate([rows.alive, new.alive])


def _strike_hidden(chans: Sequence[_Channel], rows: _Rows, shapes: Reflectors, rule: LidarRule, hiders: I64) -> int:
    """Strike every (sample, candidate) pair the chosen reflectors hide; returns how many."""
    struck = 0
    pchan = rows.chan[rows.pair_sample]
    order = np.argsort(pchan, kind="stable")
    starts = np.searchsorted(pchan[order], np.arange(len(chans) + 1))
    for ci, ch in enumerate(chans):
        sel = order[starts[ci]:starts[ci + 1]]
        sel = sel[rows.alive[sel]]
        if not len(sel):
            continue
        hid = _hidden_pairs(ch, rows.s, rows.pair_sample[sel], rows.pair_cand[sel], shapes, rule, hiders)
        rows.alive[sel[hid]] = False
        struck += int(hid.sum())
    return struck


def _short(rows: _Rows, chosen: NDArray[np.bool_]) -> bool:
    """Whether some sample sees fewer chosen reflectors than it needs (alive pairs only)."""
    ok = rows.alive & chosen[rows.pair_cand]
    n_s = len(rows.s)
    tot = np.bincount(rows.pair_sample[ok], minlength=n_s)
    ahd = np.bincount(rows.pair_sample[ok & rows.pair_ahead], minlength=n_s)
    return bool(np.any(tot < rows.need_total) or np.any(ahd < rows.need_ahead))


def _extra_counts_ok(rows: _Rows, chosen: NDArray[np.bool_], settings: Settings) -> bool:
    """Demands above check's 2 ahead / 3 in all are verified on the samples (check grades 2 / 3)."""
    if settings.min_ahead <= 2 and settings.min_total <= 3:
        return True
    return not _short(rows, chosen)


def _uncovered(topo: Topology, chans: Sequence[_Channel], rows: _Rows) -> tuple[Uncovered, ...]:
    n_s = len(rows.s)
    tot = np.bincount(rows.pair_sample, minlength=n_s)
    ahd = np.bincount(rows.pair_sample[rows.pair_ahead], minlength=n_s)
    out: list[Uncovered] = []
    for reason, have, need in (("ahead", ahd, rows.need_ahead), ("total", tot, rows.need_total)):
        bad = have < need
        if not bad.any():
            continue
        order = np.lexsort((rows.s, rows.chan))
        runs: list[list[int]] = []
        prev = -1
        for k in order:
            if bad[k] and prev >= 0 and bad[prev] and rows.chan[prev] == rows.chan[k]:
                runs[-1].append(int(k))
            elif bad[k]:
                runs.append([int(k)])
            prev = int(k)
        for run in runs:
            ch = chans[int(rows.chan[run[0]])]
            s0, s1 = float(rows.s[run[0]]), float(rows.s[run[-1]])
            if ch.heading < 0:
                s0, s1 = s1, s0
            p0 = ch.a + s0 * ch.u
            p1 = ch.a + s1 * ch.u
            out.append(Uncovered(topo.roads[ch.road].id, "+" if ch.heading > 0 else "-",
                                 (float(p0[0]), float(p0[1])), (float(p1[0]), float(p1[1])), reason,
                                 int(have[run].min()), int(need[run].max())))
    out.sort(key=lambda u: (u.road, u.direction, u.reason, u.start))
    return tuple(out)


def _drop_uncoverable(rows: _Rows) -> None:
    """Lower the demands of samples no layout can meet to what the candidates give (the rest is
    still covered as well as it can be)."""
    n_s = len(rows.s)
    tot = np.bincount(rows.pair_sample, minlength=n_s)
    ahd = np.bincount(rows.pair_sample[rows.pair_ahead], minlength=n_s)
    rows.need_total = np.minimum(rows.need_total, tot)
    rows.need_ahead = np.minimum(rows.need_ahead, ahd)


def _add_gap_samples(topo: Topology, chans: Sequence[_Channel], rows: _Rows, res: CoverageResult,
                     settings: Settings, step: float, shapes: Reflectors, rule: LidarRule, hiders: I64) -> int:
    """New samples inside every gap of ``check``: count gaps get the usual demands, geometry
    gaps one more reflector in all than their samples had."""
    seg_of: dict[tuple[int, int], list[int]] = {}
    for ci, ch in enumerate(chans):
        seg_of.setdefault((ch.road, ch.heading), []).append(ci)
    road_index = {r.id: k for k, r in enumerate(topo.roads)}
    new_c: list[int] = []
    new_s: list[float] = []
    new_a: list[int] = []
    new_t: list[int] = []
    for g in res.gaps:
        ri = road_index[g.road]
        heading = 1 if g.direction == "+" else -1
        a0, a1 = sorted((g.s_start, g.s_end))
        pts = np.unique(np.concatenate([[a0, a1, (a0 + a1) / 2], np.arange(a0, a1, max(step / 4, 0.01))]))
        for arc in pts.tolist():
            for ci in seg_of.get((ri, heading), []):
                ch = chans[ci]
                if ch.seg_offset - 1e-9 <= arc <= ch.seg_offset + ch.length + 1e-9:
                    s = min(max(arc - ch.seg_offset, 0.0), ch.length)
                    near = (rows.chan == ci) & (np.abs(rows.s - s) < 1e-6)
                    bump = 0
                    if g.reason == "geometry":
                        bump = int(rows.need_total[near].max()) + 1 if near.any() else settings.min_total + 1
                        rows.need_total[near] = bump
                        if near.any():
                            continue
                    elif near.any():
                        continue
                    new_c.append(ci)
                    new_s.append(s)
                    new_a.append(settings.min_ahead)
                    new_t.append(bump if bump else settings.min_total)
                    break
    if not new_c:
        # geometry bumps on existing samples count as progress too
        return int(sum(1 for g in res.gaps if g.reason == "geometry"))
    _append_rows(rows, chans, np.array(new_c, dtype=np.int64), np.array(new_s, dtype=float),
                 np.array(new_a, dtype=np.int64), np.array(new_t, dtype=np.int64), hiders, shapes, rule)
    return len(new_c)


def _layout_of(c: Candidates, chosen: NDArray[np.bool_]) -> Layout:
    idx = np.flatnonzero(chosen)
    paper = c.paper
    chosen_xy = c.xy[idx]
    tree = cKDTree(chosen_xy) if len(idx) else None
    calib = []
    roles = dict(paper.start_roles)
    if tree is not None and paper.calibration_nodes:
        spot_xy, spot_node = c.corner_xy, c.corner_node
        ok = np.ones(int(spot_node.max()) + 1 if len(spot_node) else 0, dtype=bool)
        d, _ = tree.query(spot_xy)
        np.logical_and.at(ok, spot_node, d <= MERGE_TOL)
        names = c.node_names
        for nid in paper.calibration_nodes:
            k = names.get(nid)
            if k is not None and ok[k]:
                calib.append(nid)
    return Layout(paper.map_name, paper.diameter, paper.height, tuple(c.ids[i] for i in idx), chosen_xy,
                  tuple(c.road[i] for i in idx), tuple(c.node[i] for i in idx), tuple(c.side[i] for i in idx),
                  tuple(calib), tuple((nid, roles[nid]) for nid in calib if nid in roles), paper.dropped,
                  paper.warnings, paper.map_path)

