"""``map-reflectors``: the as-built positions of a site's reflectors from one recorded drive.

:func:`map_reflectors` reads the drive, extracts the reflectors of every scan
(:func:`~reflectorcli.localize.extract.scan_log`), tracks and associates against the plan
(:mod:`.associate`), adjusts poses and positions jointly (:mod:`.adjust`) and compares with the
plan. Planned reflectors that the visibility rule says the drive should have seen (from at least
``MIN_EXPECTED`` of its scans) but that it never did are **missing**; those it could not see are
**not covered** (no estimate, kept at their plan spot in the as-built layout). Reflectors found
where the plan has none are **unexpected**.

A drive whose reflectors all stand on one line (a straight drive along one row) is refused:
positions across the row and the heading are then fixed by nothing but the plan.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..asbuilt.compare import within_tolerance
from ..asbuilt.layout import build_as_built
from ..errors import InputError
from ..geometry.visibility import LidarRule, Reflectors, visible
from ..io.drive import Drive, read_drive
from ..localize.extract import choose_threshold, extract_reflectors
from ..model.layout import Layout
from ..model.topology import Topology
from .adjust import adjust
from .associate import cluster_unexpected, compose, track_and_associate

__all__ = ["MIN_EXPECTED", "MIN_SCANS", "ROW_SPREAD_M", "MappingResult", "map_reflectors"]

#: a planned reflector is missing when the drive should have seen it from this many scans
MIN_EXPECTED = 5
#: a landmark is estimated when seen from at least this many scans
MIN_SCANS = 5
#: a drive is degenerate when its reflectors spread less than this across their main line
ROW_SPREAD_M = 0.3


@dataclass(frozen=True, eq=False)
class MappingResult:
    """Every planned reflector's estimate (NaN where not covered), the unexpected ones, the poses."""

    plan: Layout
    xy: NDArray[np.float64]
    std: NDArray[np.float64]
    seen: NDArray[np.int64]
    missing: tuple[str, ...]
    not_covered: tuple[str, ...]
    unexpected_xy: NDArray[np.float64]
    unexpected_std: NDArray[np.float64]
    poses: NDArray[np.float64]
    tolerance: float
    stats: dict[str, Any] = field(default_factory=dict)

    @property
    def estimated(self) -> NDArray[np.bool_]:
        return np.isfinite(self.xy[:, 0])

    @property
    def deviation(self) -> NDArray[np.float64]:
        return self.xy - self.plan.xy

    @property
    def out_of_tolerance(self) -> tuple[str, ...]:
        within = within_tolerance(self.plan.xy, self.xy, self.tolerance)
        return tuple(rid for rid, w, ok in zip(self.plan.ids, within, self.estimated) if ok and not w)

    @property
    def ok(self) -> bool:
        return not (self.missing or len(self.unexpected_xy) or self.out_of_tolerance)

    def to_json_dict(self) -> dict[str, Any]:
        """CONTRACT.md's ``map-reflectors --json`` (estimated reflectors), plus extras."""
        def r6(v: Any) -> float:
            return round(float(v), 6)

        refl = []
        for k in np.flatnonzero(self.estimated):
            dx, dy = self.deviation[k]
            refl.append({"id": self.plan.ids[k], "x": r6(self.xy[k, 0]), "y": r6(self.xy[k, 1]),
                         "std_m": r6(self.std[k]), "dx": r6(dx), "dy": r6(dy), "error_m": r6(math.hypot(dx, dy)),
                         "scans": int(self.seen[k])})
        return {"reflectors": refl, "missing": list(self.missing),
                "unexpected": [{"x": r6(x), "y": r6(y), "std_m": r6(s)}
                               for (x, y), s in zip(self.unexpected_xy.tolist(), self.unexpected_std.tolist())],
                "out_of_tolerance": list(self.out_of_tolerance), "not_covered": list(self.not_covered),
                "tolerance_m": self.tolerance, **self.stats}

    def as_built(self, topo: Topology) -> Layout:
        """The as-built layout by the rule of :mod:`reflectorcli.asbuilt.layout`: the estimates,
        without the missing ones, with the unexpected ones added (ids ``U1``, ``U2``, …); a
        not-covered reflector stays at its plan spot (the drive says nothing against it)."""
        gone = set(self.missing)
        at = np.where(self.estimated[:, None], self.xy, self.plan.xy)
        found = {rid: (float(at[k, 0]), float(at[k, 1])) for k, rid in enumerate(self.plan.ids) if rid not in gone}
        unexpected = [(f"U{k + 1}", float(x), float(y)) for k, (x, y) in enumerate(self.unexpected_xy.tolist())]
        return build_as_built(topo, self.plan, found, unexpected, self.out_of_tolerance)


#: scans used: one per this much travel, or this much turn
MIN_STEP_M = 0.15
MIN_TURN = math.radians(3.0)


def _moving_scans(odom: NDArray[np.float64]) -> NDArray[np.int64]:
    keep = [0]
    last = odom[0]
    for k in range(1, len(odom)):
        p = odom[k]
        if math.hypot(p[0] - last[0], p[1] - last[1]) >= MIN_STEP_M or abs(p[2] - last[2]) >= MIN_TURN:
            keep.append(k)
            last = p
    return np.array(keep, dtype=np.int64)


def _refuse(file: str, message: str, hint: str) -> InputError:
    return InputError.single(file, message, hint=hint)


def map_reflectors(bag: str | Path, plan: Layout, lidar: Any, *, obstacles: list[Any] | None = None,
                   tolerance: float = 0.02, start: tuple[float, float, float] | None = None,
                   topic: str | None = None, progress: Callable[[str, float], None] | None = None,
                   drive: Drive | None = None) -> MappingResult:
    """Map the reflectors of the drive in ``bag`` against ``plan`` (see the module docstring).

    ``start``: the vehicle's (base_link) map pose at the first scan, when the bag has no
    ``map -> odom`` transform. ``obstacles``: the map's obstacle polygons (for what the drive
    should have seen).
    """
    t0 = time.perf_counter()
    file = str(bag)
    say = progress or (lambda stage, f: None)
    say("reading the bag", 0.0)
    drive = drive or read_drive(bag, topic=topic)
    radius = plan.diameter / 2.0
    times_all = np.array([f.t for f in drive.frames])
    if times_all[-1] < drive.odom_t[0] - 1.0 or times_all[0] > drive.odom_t[-1] + 1.0:
        raise _refuse(file, "the scans and the odometry do not overlap in time", "record both in the same drive")
    mount = np.array(drive.mount if drive.mount is not None else (float(lidar.mount_x), 0.0, 0.0))
    odom_base_all = drive.odom_at(times_all)
    if drive.map_odom is not None:
        base0 = compose(np.array(drive.map_odom), odom_base_all[:1])[0]
    elif start is not None:
        base0 = np.array(start, dtype=float)
    else:
        raise _refuse(file, "the bag has no map -> odom transform to start from",
                      "give the vehicle's pose at the first scan with --start X,Y,HEADING_DEG")
    # the scans to use: one every MIN_STEP_M of travel or MIN_TURN of turn (standing adds nothing)
    pick = _moving_scans(odom_base_all)
    frames = [drive.frames[k] for k in pick]
    times = times_all[pick]
    say(f"extracting reflectors from {len(frames)} of {len(drive.frames)} scans", 0.1)
    thr, _method = choose_threshold(list(drive.frames))
    odom_base = odom_base_all[pick]
    odom_laser = compose(odom_base, np.broadcast_to(mount, odom_base.shape))
    start_laser = compose(base0, mount)[0]
    dets = []
    for k, f in enumerate(frames):
        d = extract_reflectors(f, radius=radius, threshold=thr)
        dets.append((d.ranges, d.bearings, d.hits))
        if k % 50 == 0:
            say("extracting reflectors", 0.1 + 0.2 * k / max(len(frames), 1))
    say("tracking and associating", 0.3)
    obs = track_and_associate(times, dets, odom_laser, start_laser, plan.xy, min_step=0.0, min_turn=0.0,
                              progress=lambda f: say("tracking and associating", 0.3 + 0.2 * f))
    n_plan = len(plan)
    full = obs.hits >= 2  # a single beam on an edge gives a biased centre: it counts as seen only
    free = (obs.landmark < 0) & full
    centres, label = cluster_unexpected(obs.free[free], obs.scan[free])
    lm = np.where(full, obs.landmark, -1)
    idx_free = np.flatnonzero(free)
    lm[idx_free[label >= 0]] = n_plan + label[label >= 0]
    use = lm >= 0

    def scans_per_landmark(mask: NDArray[np.bool_], ids: NDArray[np.int64]) -> NDArray[np.int64]:
        if not mask.any():
            return np.zeros(n_plan + len(centres), dtype=np.int64)
        pairs = np.unique(np.column_stack([obs.scan[mask], ids[mask]]), axis=0)
        return np.bincount(pairs[:, 1], minlength=n_plan + len(centres))

    counts = scans_per_landmark(use, lm)
    seen_any = scans_per_landmark(obs.landmark >= 0, obs.landmark)
    est_lm = np.flatnonzero(counts >= MIN_SCANS)
    planned_seen = est_lm[est_lm < n_plan]
    if len(planned_seen) < 3:
        raise _refuse(file, f"the drive saw {len(planned_seen)} planned reflector(s) from {MIN_SCANS} scans or more",
                      "is the plan the site's, and does the drive start where the bag's map -> odom (or --start) says?")
    seen_xy = plan.xy[planned_seen]
    spread = float(np.sqrt(np.linalg.eigvalsh(np.cov(seen_xy.T))[0])) if len(seen_xy) > 2 else 0.0
    if spread < ROW_SPREAD_M:
        raise _refuse(file, f"degenerate drive: the {len(planned_seen)} reflectors it saw stand on one line "
                            f"(spread across it {spread * 1000:.0f} mm)",
                      "positions across the row and the heading would rest on the plan alone; drive past "
                      "reflectors on both sides or around a corner")
    remap = -np.ones(n_plan + len(centres), dtype=np.int64)
    remap[est_lm] = np.arange(len(est_lm))
    sel = use & (remap[np.where(lm >= 0, lm, 0)] >= 0)
    lm0 = np.vstack([plan.xy, centres])[est_lm] if len(centres) else plan.xy[est_lm]
    say(f"adjusting {len(obs.poses)} poses and {len(est_lm)} reflectors", 0.5)
    adj = adjust(obs.poses, obs.odom, lm0, est_lm < n_plan, np.vstack([plan.xy, centres])[est_lm]
                 if len(centres) else plan.xy[est_lm], obs.scan[sel], remap[lm[sel]], obs.ranges[sel],
                 obs.bearings[sel], range_std=float(lidar.range_noise), bearing_std=float(lidar.bearing_noise),
                 hits=obs.hits[sel])
    std = np.sqrt(np.maximum(np.linalg.eigvalsh(adj.cov)[:, -1], 0.0)) if len(adj.cov) else np.zeros(0)
    xy = np.full((n_plan, 2), np.nan)
    sd = np.full(n_plan, np.nan)
    pm = est_lm < n_plan
    xy[est_lm[pm]] = adj.landmarks[pm]
    sd[est_lm[pm]] = std[pm]
    # ---- what the drive should have seen: the rule from the adjusted poses (every few scans)
    say("checking coverage", 0.9)
    rule = LidarRule.from_lidar(lidar)
    refl = Reflectors.cylinders(plan.xy, plan.diameter)
    sight = None
    if obstacles:
        import shapely

        union = shapely.union_all(obstacles)

        def sight(lxy: Any, q: Any) -> Any:
            lines = shapely.linestrings([[[lxy[0], lxy[1]], [x, y]] for x, y in np.asarray(q)])
            return ~shapely.intersects(lines, union)
    expected = np.zeros(n_plan, dtype=np.int64)
    step = max(1, len(adj.poses) // 300)
    for p in adj.poses[::step]:
        expected += visible((p[0], p[1]), p[2], refl, rule, sight=sight)
    expected *= step
    seen_scans = seen_any[:n_plan]
    missing = tuple(plan.ids[k] for k in range(n_plan) if seen_scans[k] == 0 and expected[k] >= MIN_EXPECTED)
    not_cov = tuple(plan.ids[k] for k in range(n_plan)
                    if not np.isfinite(xy[k, 0]) and plan.ids[k] not in set(missing))
    um = ~pm
    stats = {"scans": len(drive.frames), "poses": len(obs.poses), "fixed_scans": obs.fixed,
             "observations": int(sel.sum()), "rms_range_residual_m": round(adj.rms_range_m, 6),
             "rms_bearing_residual_deg": round(math.degrees(adj.rms_bearing_rad), 6),
             "function_evaluations": adj.iterations, "range_offset_m": round(adj.range_offset_m, 6),
             "install_scatter_m": round(adj.scatter_m, 6), "wall_time_s": round(time.perf_counter() - t0, 3)}
    say("done", 1.0)
    return MappingResult(plan=plan, xy=xy, std=sd, seen=seen_scans.astype(np.int64), missing=missing,
                         not_covered=not_cov, unexpected_xy=adj.landmarks[um], unexpected_std=std[um],
                         poses=adj.poses, tolerance=float(tolerance), stats=stats)
