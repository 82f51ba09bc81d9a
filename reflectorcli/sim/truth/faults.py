"""Faults that happen to the vehicle and its world (issue 20): slips, kidnaps, movers, dirty and
knocked reflectors.

- A **slip** (``disturbance.slips``) is an unsensed jump of the true pose, in the vehicle frame
  (``dx_m`` forward, ``dy_m`` left, ``dheading_deg``), when the vehicle passes within
  :data:`SLIP_AT_M` of ``at`` or has driven ``at_m`` metres: the body moves, the odometer and the
  gyro do not see it.
- A **kidnap** (``disturbance.kidnaps``) carries the stopped vehicle to ``to`` after a goal (the
  run loop calls :meth:`Faults.carry`).
- **Movers** (``disturbance.movers``) are discs ``size_m`` wide (people, forklifts) moving along a
  path at ``speed_mps`` from ``start_s`` (back and forth with ``loop``): a return whose ray passes
  through one is blocked; a ``reflective`` one (a safety vest) returns like a reflector from its
  centre, when the lidar's rule would see a reflector there (range, field of view, not blocked by
  another mover).
- A **degraded** reflector (``world.degraded``) is seen only up to ``range_scale`` of the
  reflector range; a **knocked** one (``world.knocked``) stands ``(dx_m, dy_m)`` from its place
  from ``at_s`` on (its returns come from the new place with the same noise; whether the move
  changes what hides it is not modelled).

The scan faults act on the lidar's returns after the compiled kernel
(:func:`~reflectorcli.sim.truth.lidar_kernel.scan_rule`) made them, so a mission without faults
runs the kernel's returns unchanged (same bytes out). The vests' noise comes from a stream of its
own (:data:`FAULT_STREAM`): the faults change no other noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .sensors import Scan
from .vehicle import Body

__all__ = ["FAULT_STREAM", "SLIP_AT_M", "Slip", "Mover", "Faults", "build_faults", "mover_position"]

#: spawn key of the faults' noise stream ("FALT"): apart from the run's noise streams
FAULT_STREAM = 0x46414C54
#: a slip at ``at`` happens when the vehicle passes within this of it
SLIP_AT_M = 0.1


@dataclass
class Slip:
    at: tuple[float, float] | None
    at_m: float | None
    dx: float
    dy: float
    dheading: float
    done: bool = False


@dataclass(frozen=True)
class Mover:
    id: str
    path: NDArray[np.float64]
    #: cumulative distance along the path at each point
    cum: NDArray[np.float64]
    speed: float
    radius: float
    start: float
    loop: bool
    reflective: bool


def mover_position(m: Mover, t: float) -> tuple[float, float]:
    """Where mover ``m`` is at time ``t`` (at its first point before it starts)."""
    total = float(m.cum[-1])
    s = max(0.0, t - m.start) * m.speed
    if total <= 0.0:
        return float(m.path[0, 0]), float(m.path[0, 1])
    if m.loop:
        s = s % (2.0 * total)
        if s > total:
            s = 2.0 * total - s
    else:
        s = min(s, total)
    k = int(np.searchsorted(m.cum, s, side="right")) - 1
    k = min(max(k, 0), len(m.cum) - 2)
    seg = float(m.cum[k + 1] - m.cum[k])
    u = (s - float(m.cum[k])) / seg if seg > 0 else 0.0
    p, q = m.path[k], m.path[k + 1]
    return float(p[0] + u * (q[0] - p[0])), float(p[1] + u * (q[1] - p[1]))


class Faults:
    """The faults of one run, in the truth's time."""

    def __init__(self, slips: list[Slip], movers: list[Mover], degraded: dict[int, float],
                 knocked: list[tuple[int, float, float, float]], *, reflector_range: float, max_range: float,
                 half_fov: float, range_noise: float, bearing_noise: float, seed: int) -> None:
        self.slips = slips
        self.movers = movers
        self.degraded = degraded
        self.knocked = knocked
        self.reflector_range = reflector_range
        self.max_range = max_range
        self.half_fov = half_fov
        self.range_noise, self.bearing_noise = range_noise, bearing_noise
        self._rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(FAULT_STREAM,)))
        self.acts_on_scans = bool(movers or degraded or knocked)
        #: the slips that happened: (t, x, y) of the body before the jump
        self.slipped: list[tuple[float, float, float]] = []
        #: returns a mover blocked, and vest returns given
        self.blocked = 0
        self.vest_returns = 0

    # ------------------------------------------------------------------ the body
    def step(self, t: float, body: Body) -> bool:
        """Apply the slips due at time ``t``; True when one happened this step."""
        hit = False
        for s in self.slips:
            if s.done:
                continue
            if s.at_m is not None:
                due = body.distance >= s.at_m
            else:
                ax, ay = s.at  # type: ignore[misc]
                due = (body.x - ax) ** 2 + (body.y - ay) ** 2 <= SLIP_AT_M * SLIP_AT_M
            if due:
                s.done = True
                hit = True
                self.slipped.append((t, body.x, body.y))
                c, sn = math.cos(body.heading), math.sin(body.heading)
                body.x += c * s.dx - sn * s.dy
                body.y += sn * s.dx + c * s.dy
                body.heading = math.remainder(body.heading + s.dheading, 2.0 * math.pi)
        return hit

    @staticmethod
    def carry(body: Body, to: tuple[float, float, float]) -> None:
        """A kidnap: the stopped body is carried to ``to`` (x, y, heading in radians)."""
        body.x, body.y, body.heading = to
        body.v = body.w = 0.0

    # ------------------------------------------------------------------ the lidar
    def scan(self, sc: Scan, t: float, lx: float, ly: float, heading: float, world_xy: NDArray[np.float64]) -> Scan:
        """The scan ``sc`` (from the lidar pose ``lx, ly, heading``) as the faults leave it."""
        r, b, truth = sc.ranges, sc.bearings, sc.truth
        keep = np.ones(len(r), dtype=bool)
        if self.knocked and len(r):
            for j, at_s, dx, dy in self.knocked:
                if t < at_s or not np.any(truth == j):
                    continue
                if r is sc.ranges:
                    r = r.copy()
                    b = b.copy()
                qx, qy = float(world_xy[j, 0]), float(world_xy[j, 1])
                r0 = math.hypot(qx - lx, qy - ly)
                b0 = math.atan2(qy - ly, qx - lx) - heading
                nx, ny = qx + dx, qy + dy
                for i in np.flatnonzero(truth == j).tolist():
                    r[i] = math.hypot(nx - lx, ny - ly) + (float(r[i]) - r0)
                    b[i] = math.remainder(math.atan2(ny - ly, nx - lx) - heading
                                          + math.remainder(float(b[i]) - b0, 2 * math.pi), 2 * math.pi)
        if self.degraded and len(r):
            for j, scale in self.degraded.items():
                keep &= ~((truth == j) & (r > scale * self.reflector_range))
        extra_r: list[float] = []
        extra_b: list[float] = []
        if self.movers:
            discs = []
            for m in self.movers:
                mx, my = mover_position(m, t)
                d = math.hypot(mx - lx, my - ly)
                if d - m.radius <= self.max_range:
                    discs.append((mx, my, m.radius, d, m.reflective))
            if discs and len(r):
                # a return is blocked when its ray meets a disc nearer than the return
                cu, su = np.cos(b + heading), np.sin(b + heading)
                for mx, my, rad, d, _refl in discs:
                    ox, oy = mx - lx, my - ly
                    al = ox * cu + oy * su
                    perp2 = (ox * ox + oy * oy) - al * al
                    hit = (al > 0) & (perp2 <= rad * rad) & (al - np.sqrt(np.maximum(rad * rad - perp2, 0.0)) < r)
                    self.blocked += int(np.count_nonzero(hit & keep))
                    keep &= ~hit
            for k, (mx, my, rad, d, refl) in enumerate(discs):
                if not refl or d > self.reflector_range or d <= rad:
                    continue
                bb = math.remainder(math.atan2(my - ly, mx - lx) - heading, 2 * math.pi)
                if abs(bb) > self.half_fov:
                    continue
                # hidden by another mover nearer on the same ray?
                hidden = False
                for k2, (m2x, m2y, rad2, d2, _r2) in enumerate(discs):
                    if k2 == k or d2 >= d:
                        continue
                    ox, oy = m2x - lx, m2y - ly
                    ux, uy = (mx - lx) / d, (my - ly) / d
                    along = ox * ux + oy * uy
                    if along > 0 and (ox * ox + oy * oy) - along * along <= rad2 * rad2:
                        hidden = True
                        break
                if hidden:
                    continue
                z = self._rng.standard_normal(2)
                extra_r.append(d + self.range_noise * float(z[0]))
                extra_b.append(bb + self.bearing_noise * float(z[1]))
                self.vest_returns += 1
        if keep.all() and not extra_r and r is sc.ranges:
            return sc
        clean = sc.clean
        r, b, truth = r[keep], b[keep], truth[keep]
        if clean is not None:
            clean = clean[keep]
        if extra_r:
            r = np.concatenate([r, np.array(extra_r)])
            b = np.concatenate([b, np.array(extra_b)])
            truth = np.concatenate([truth, np.full(len(extra_r), -1, dtype=np.int64)])
            if clean is not None:
                clean = np.concatenate([clean, np.ones(len(extra_r), dtype=bool)])
        return Scan(np.ascontiguousarray(r), np.ascontiguousarray(b), np.ascontiguousarray(truth), sc.visible, clean)


def build_faults(mission: Any, world_ids: tuple[str, ...], lidar: Any, seed: int) -> Faults | None:
    """The faults of ``mission`` against the lidar's world (ids of the world's reflectors), or None
    when it has none."""
    d = mission.spec.disturbance
    w = mission.spec.world
    if not (d.slips or d.movers or w.degraded or w.knocked):
        return None
    index = {rid: k for k, rid in enumerate(world_ids)}
    slips = [Slip(tuple(s.at) if s.at is not None else None, s.at_m, s.dx_m, s.dy_m, math.radians(s.dheading_deg))
             for s in d.slips]
    movers = []
    for m in d.movers:
        path = np.array(m.path, dtype=float).reshape(-1, 2)
        if len(path) == 1:
            path = np.vstack([path, path])
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
        movers.append(Mover(m.id, path, cum, m.speed_mps, m.size_m / 2.0, m.start_s, m.loop, m.reflective))
    degraded = {index[g.id]: g.range_scale for g in w.degraded if g.id in index}
    knocked = [(index[k.id], k.at_s, k.dx_m, k.dy_m) for k in w.knocked if k.id in index]
    return Faults(slips, movers, degraded, knocked, reflector_range=lidar.reach,
                  max_range=lidar.max_range, half_fov=lidar._half_fov, range_noise=lidar.range_noise,
                  bearing_noise=lidar.bearing_noise, seed=seed)
