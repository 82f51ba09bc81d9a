"""A run as a ROS bag's streams (issue 15): truth, the AGV's own sensors, and lidar scans
rendered beam by beam from the world.

:class:`Recorder` is the simulator's ``tap``: every step it keeps the true pose and speeds, the
step sensors' readings (odometer, gyro, compass) and the estimate. :func:`bag_streams` turns
that into the messages' contents (plain arrays, :class:`~reflectorcli.io.bagwriter.BagStreams`):

- ``/scan``: every ``1 / rate_hz`` of simulated time, the lidar's true pose, every beam at
  ``resolution_deg`` across ``fov_deg`` to the nearest surface of the world
  (:func:`~reflectorcli.geometry.beams.render_beams`: reflectors as discs, the map's and the
  world's obstacles), with range noise; intensity high on reflectors (and shiny spots), low on
  everything else, ``inf`` beyond range;
- ``/odom``: the pose dead-reckoned from the odometer and the gyro as the AGV reads them (its
  own frame ``odom``, starting at the identity), speeds from the same readings;
- ``/imu``: the gyro's rate and the compass's heading;
- ``/ground_truth``: the true pose and speeds in ``map``;
- ``/tf``: ``map -> odom`` (the AGV's estimate against its odometry) and ``odom -> base_link``;
  ``/tf_static``: ``base_link -> laser`` (the mount).

The renderer's noise and intensities come from a stream of their own (:data:`BAG_STREAM`), so
writing a bag changes nothing in the run.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..geometry.beams import NO_HIT, OBSTACLE, beam_angles, outline_segments, render_beams
from ..io.bagwriter import BagStreams
from .truth.world import World

__all__ = ["BAG_STREAM", "REFLECTOR_INTENSITY", "SURFACE_INTENSITY", "Recorder", "bag_streams", "record_run", "render_scan"]

#: spawn key of the renderer's noise ("BAGS")
BAG_STREAM = 0x42414753
#: intensity of a reflector return at 0 m (falls to half at the lidar's maximum range)
REFLECTOR_INTENSITY = 12000.0
#: intensity of an ordinary surface return (shelves, walls), before its spread
SURFACE_INTENSITY = 600.0
#: /odom, /imu and /tf are written at most this often (Hz)
ODOM_RATE_HZ = 50.0


class Recorder:
    """The simulator's ``tap``: one row per step (truth, readings, estimate)."""

    def __init__(self) -> None:
        self.rows: list[tuple[float, ...]] = []

    def __call__(self, t: float, body: Any, reading: tuple[float, float, float], est: Any) -> None:
        ex, ey, eh = (est.x, est.y, est.heading) if est is not None else (math.nan, math.nan, math.nan)
        self.rows.append((t, body.x, body.y, body.heading, body.v, body.w, reading[0], reading[1], reading[2],
                          ex, ey, eh))

    def arrays(self) -> dict[str, NDArray[np.float64]]:
        a = np.array(self.rows, dtype=float).reshape(-1, 12)
        names = ("t", "x", "y", "h", "v", "w", "odo", "gyro", "compass", "ex", "ey", "eh")
        return {n: a[:, k] for k, n in enumerate(names)}


def render_scan(world: World, segments: NDArray[np.float64], lidar: Any, x: float, y: float, heading: float,
                rng: np.random.Generator | None = None, angles: NDArray[np.float64] | None = None
                ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """One scan from the lidar pose: ranges (noisy; ``inf`` for no return), intensities, and what
    each beam hit (world reflector index, or :data:`OBSTACLE` / :data:`NO_HIT`)."""
    if angles is None:
        angles = beam_angles(float(getattr(lidar, "fov", 2 * math.pi)), float(lidar.resolution))
    r, hit = render_beams(x, y, heading, angles, world.xy, world.radius, segments, max_range=float(lidar.max_range),
                          min_range=float(lidar.min_range))
    n = len(r)
    ok = np.isfinite(r)
    inten = np.zeros(n)
    refl = hit >= 0
    reach = float(getattr(lidar, "reflector_range", None) or lidar.max_range)
    inten[refl] = REFLECTOR_INTENSITY * (1.0 - 0.5 * np.minimum(r[refl] / float(lidar.max_range), 1.0))
    inten[refl & (r > reach)] = SURFACE_INTENSITY  # beyond the reflector's range it reads as a surface
    inten[hit == OBSTACLE] = SURFACE_INTENSITY
    if rng is not None:
        e = rng.standard_normal(2 * n)
        r = np.where(ok, r + float(lidar.range_noise) * e[:n], r)
        inten = np.where(ok, inten * (1.0 + 0.15 * np.clip(e[n:], -3, 3)), 0.0)
        r = np.where(ok & (r < float(lidar.min_range)), np.inf, r)
    inten[~ok] = 0.0
    hit = np.where(ok, hit, NO_HIT)
    return r, inten, hit


def bag_streams(mission: Any, world: World, rec: Recorder, *, seed: int) -> BagStreams:
    """The bag's streams of a recorded run (see the module docstring)."""
    a = rec.arrays()
    topo = mission.topo
    lid = topo.lidar
    mx = float(lid.mount_x)
    t = a["t"]
    n = len(t)
    # ---- odometry as the AGV sees it: odometer travel along the gyro-integrated heading
    dt = np.diff(np.concatenate([[0.0], t]))
    gyro = a["gyro"]
    oh = np.cumsum(gyro * dt)
    mid = oh - 0.5 * gyro * dt
    ox = np.cumsum(a["odo"] * np.cos(mid))
    oy = np.cumsum(a["odo"] * np.sin(mid))
    with np.errstate(invalid="ignore", divide="ignore"):
        ov = np.where(dt > 0, a["odo"] / np.where(dt > 0, dt, 1.0), 0.0)
    # the estimate where there is one (not while calibrating at rest): map -> odom = est * odom^-1
    ex, ey, eh = a["ex"].copy(), a["ey"].copy(), a["eh"].copy()
    have = np.isfinite(ex)
    if not have.any():
        ex[:], ey[:], eh[:] = a["x"], a["y"], a["h"]
    else:
        idx = np.maximum.accumulate(np.where(have, np.arange(n), -1))
        first = int(np.argmax(have))
        idx[idx < 0] = first
        ex, ey, eh = ex[idx], ey[idx], eh[idx]
    mo_h = eh - oh
    c, s = np.cos(mo_h), np.sin(mo_h)
    mo_x = ex - (c * ox - s * oy)
    mo_y = ey - (s * ox + c * oy)
    every = max(1, int(round((1.0 / ODOM_RATE_HZ) / float(mission.spec.sim.dt_s))))
    o = np.arange(0, n, every)
    # ---- scans every lidar period of simulated time, at the first step at or after it
    period = 1.0 / float(lid.rate_hz)
    k_scan = np.floor(t / period + 1e-9).astype(np.int64)
    first_of = np.flatnonzero(np.diff(np.concatenate([[-1], k_scan])) > 0)
    angles = beam_angles(float(getattr(lid, "fov", 2 * math.pi)), float(lid.resolution))
    segments = outline_segments([ob.polygon for ob in topo.obstacles] + list(world.obstacles))
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(BAG_STREAM,)))
    ranges = np.empty((len(first_of), len(angles)), dtype=np.float32)
    inten = np.empty_like(ranges)
    for j, i in enumerate(first_of):
        h = float(a["h"][i])
        r, it, _ = render_scan(world, segments, lid, float(a["x"][i]) + mx * math.cos(h),
                               float(a["y"][i]) + mx * math.sin(h), h, rng, angles)
        ranges[j] = r
        inten[j] = it
    return BagStreams(
        scan_t=t[first_of], angle_min=float(angles[0]), angle_increment=float(lid.resolution),
        range_min=float(lid.min_range), range_max=float(lid.max_range), scan_time=period,
        ranges=ranges, intensities=inten,
        odom_t=t[o], odom_pose=np.column_stack([ox[o], oy[o], oh[o]]), odom_twist=np.column_stack([ov[o], gyro[o]]),
        odom_std=(max(float(mission.spec.sensors.odometer_noise), 1e-4),
                  max(math.radians(mission.spec.sensors.gyro_noise_deg_s), 1e-5)),
        imu_rate=gyro[o], imu_heading=a["compass"][o],
        imu_std=(max(math.radians(mission.spec.sensors.gyro_noise_deg_s), 1e-5),
                 max(math.radians(mission.spec.sensors.compass_noise_deg), 1e-4)),
        truth_pose=np.column_stack([a["x"][o], a["y"][o], a["h"][o]]),
        truth_twist=np.column_stack([a["v"][o], a["w"][o]]),
        map_odom=np.column_stack([mo_x[o], mo_y[o], mo_h[o]]),
        laser_mount=(mx, 0.0, float(getattr(topo.reflectors, "height", 0.2))),
    )


def record_run(mission: Any, bag: Any, *, fmt: str = "ros2", storage: str = "sqlite3", seed: int | None = None,
               scheme: str | None = None, record_trace: bool = False, progress: Any = None,
               ros_distro: str = "humble") -> tuple[Any, Any]:
    """Run ``mission`` and write it as a bag at ``bag``: ``(RunResult, the bag's path)``. The run
    is the same as without a bag (the recorder only reads)."""
    from ..io.bagwriter import write_bag
    from .runner import simulate
    from .truth.world import mission_world

    rec = Recorder()
    run_seed = mission.seed if seed is None else int(seed)
    result = simulate(mission, seed=run_seed, scheme=scheme, record_trace=record_trace, tap=rec)
    streams = bag_streams(mission, mission_world(mission, run_seed), rec, seed=run_seed)
    return result, write_bag(bag, streams, fmt=fmt, storage=storage, progress=progress,  # type: ignore[arg-type]
                             ros_distro=ros_distro)
