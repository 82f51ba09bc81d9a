"""The mission runner: the vehicle, its sensors and its software on simulated time.

:func:`simulate` drives a :class:`~reflectorcli.sim.mission.Mission` leg by leg: calibration on
the start node, then for each straight of the route a turn on the spot to its direction and a
drive to its end (accelerate, cruise, brake to a stop on the node), with a lidar scan every
``1 / rate_hz`` seconds. Truth (the vehicle's real pose) is kept apart from what the software
believes; the result scores one against the other.

Each step is the same named parts in the same order: the road controller's commands from the
estimate (:class:`~reflectorcli.sim.control.RoadController`) through the drive's yaw-rate loop
(:class:`~reflectorcli.sim.drive.YawRateLoop`), the vehicle model
(:class:`~reflectorcli.sim.vehicle.Body`, by :func:`~reflectorcli.sim.vehicle.update`), the
step sensors (:class:`~reflectorcli.sim.sensors.StepSensors`), the estimator's prediction
(:class:`~reflectorcli.sim.ekf.PoseEKF`), scoring
(:class:`~reflectorcli.sim.scoring.Scorer`), on scan steps the scan handler
(:class:`~reflectorcli.sim.scan.ScanHandler`) and the controller's correction, and the trace
(:class:`~reflectorcli.sim.result.TraceRecorder`). Each part keeps its own state; the parts
work on plain floats with pre-drawn noise, the per-scan work is vectorised in
:mod:`~reflectorcli.sim.sensors` and the localizer.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from reflectorcli.geometry.visibility import LidarRule
from reflectorcli.localize.localizer import Localizer
from reflectorcli.model.vocab import SCHEME_NAMES, scheme_for

from ..errors import UsageError
from .agv.control import RoadController
from .agv.drive import OpenDrive, YawRateLoop
from .agv.ekf import EkfNoise, PoseEKF
from .agv.estimator import Calibration, EdgeGuard, MismatchHandler, TrackingLocalizer, calibrate, make_corner_localizer
from .agv.recovery import Recovery
from .counters import LegCounters
from .faultlog import FaultLog
from .mission import Mission, Road, Straight, plan_legs, time_limit
from .result import CalibrationRecord, Estimate, LegResult, RunResult, TraceRecorder, leg_figures
from .agv.scan import MovingCalibration, ScanHandler
from .scoring import WRONG_RESET_M, Scorer
from .truth.faults import build_faults
from .truth.plant import Truth
from .truth.sensors import Lidar, Pool, StepSensors, Zone
from .truth.vehicle import Body, VehicleParams
from .truth.world import World, mission_world

__all__ = ["SCHEMES", "simulate", "time_limit", "resolve_scheme", "sim_parts", "vehicle_params"]

SCHEMES = SCHEME_NAMES
#: the pose covariance of a lost estimate (10 m, 1 rad): the upper triangle xx, xy, xh, yy, yh, hh
LOST_POSE_COV = (100.0, 0.0, 0.0, 100.0, 0.0, 1.0)
#: step noises drawn at a time (odometer, gyro, compass per step)
_STEP_BLOCK = 3 * 1024
#: scan noises drawn at a time (the lidar kernel reserves a scan's worth and takes what it uses)
_SCAN_BLOCK = 1 << 13


def resolve_scheme(mission: Mission, scheme: str | None) -> str:
    s = scheme if scheme is not None else mission.spec.control.scheme
    if s not in SCHEMES:
        raise UsageError(f"unknown scheme '{s}'", hint=f"use one of {', '.join(SCHEMES)}")
    return scheme_for(s, mission.topo.lattice.spacing)



@dataclass
class _Parts:
    lidar: Lidar
    localizer: Localizer
    tracker: TrackingLocalizer
    #: what the lidar sees (the plan unless the mission has a ``world:`` section)
    world: World | None = None


def sim_parts(mission: Mission, seed: int | None = None) -> _Parts:
    """The lidar model and localizer of a mission, built once and cached on the mission; the
    lidar sees the run's world (:func:`~reflectorcli.sim.world.mission_world`), the localizer
    keeps the plan."""
    spec = mission.spec
    topo = mission.topo
    lid = topo.lidar
    def zone(zid: str, rect: Sequence[float], rate: float = 0.0) -> Zone:
        x0, y0, x1, y1 = rect
        return Zone(zid, x0, y0, x1, y1, rate=rate)

    zones = [zone(z.id, z.rect, z.false_per_scan * spec.disturbance.sunlight_scale) for z in topo.interference]
    zones += [zone(z.id, z.rect, z.false_per_scan * spec.disturbance.sunlight_scale)
              for z in spec.disturbance.interference]
    outages = [zone(z.id, z.rect) for z in spec.disturbance.lidar_outages]
    cache = mission.cache
    world = mission_world(mission, seed)
    ls = spec.localization
    key = ("parts", spec.sensors.miss_prob, tuple(zones), tuple(outages), world.key, ls.edge_guard,
           ls.edge_guard_margin_m)
    parts = cache.get(key)
    if parts is None:
        cells = cache.setdefault("visibility_cells", {}) if world.is_plan else {}
        lidar = Lidar(world.xy, diameter=mission.layout.diameter,
                      obstacles=[o.polygon for o in topo.obstacles] + list(world.obstacles), max_range=lid.max_range,
                      min_range=lid.min_range, resolution=lid.resolution, range_noise=lid.range_noise,
                      bearing_noise=lid.bearing_noise, miss_prob=spec.sensors.miss_prob,
                      interference=zones, outages=outages, cells=cells,
                      cell=min(1.0, topo.lattice.spacing),  # finer grids: finer cells, fewer uncertain rays
                      rule=LidarRule.from_lidar(lid))
        localizer = cache.get("localizer")
        if localizer is None:
            # the AGV's full localizer (the fallback of the tracking fix) with the edge filter
            localizer = cache["localizer"] = Localizer.from_layout(mission.layout, lid, edge_filter=True)
        guard = None
        if ls.edge_guard:
            # the software's own sensing model: the plan and the mapped obstacles (its cells are
            # shared across runs and, when the world is the plan, with the lidar's)
            predictor = Lidar(localizer.xy, diameter=mission.layout.diameter, obstacles=[o.polygon for o in topo.obstacles],
                              max_range=lid.max_range, min_range=lid.min_range, resolution=lid.resolution,
                              range_noise=0.0, bearing_noise=0.0, cells=cache.setdefault("visibility_cells", {}),
                              cell=min(1.0, topo.lattice.spacing), rule=LidarRule.from_lidar(lid))
            guard = EdgeGuard(predictor, ls.edge_guard_margin_m)
        parts = _Parts(lidar, localizer, TrackingLocalizer(localizer, guard=guard), world)
        for k in [k for k in cache if isinstance(k, tuple) and k[0] == "parts"]:
            del cache[k]  # one lidar setting at a time: tuning sweeps would pile them up
        cache[key] = parts
    return parts


def vehicle_params(mission: Mission) -> VehicleParams:
    """The mission's vehicle in SI units."""
    vs = mission.spec.vehicle
    return VehicleParams(dt=float(mission.spec.sim.dt_s), wheel_base=vs.wheel_base_m, max_speed=vs.speed_mps,
                         accel=vs.accel_mps2, max_turn_rate=math.radians(vs.turn_rate_deg_s),
                         turn_accel=math.radians(vs.turn_accel_deg_s2), mismatch=vs.wheel_radius_mismatch,
                         radius_error=vs.wheel_radius_error, heading_bias=math.radians(vs.heading_bias_deg_per_m),
                         steering_lag=vs.steering_lag_s)


def simulate(mission: Mission, *, seed: int | None = None, scheme: str | None = None,
             record_trace: bool = False, tap: Any = None) -> RunResult:
    """Run ``mission`` once; ``seed`` None uses the mission's seed, ``scheme`` overrides the file's.

    ``tap``: called every step as ``tap(t, body, reading, est)`` (``reading`` the step sensors'
    odometer, gyro and compass; :class:`~reflectorcli.sim.recording.Recorder` keeps them for a
    bag); it changes nothing in the run."""
    t_wall = time.perf_counter()
    seed = mission.seed if seed is None else int(seed)
    sch = resolve_scheme(mission, scheme)
    spec = mission.spec
    topo = mission.topo
    vs, ss, ls = spec.vehicle, spec.sensors, spec.localization
    dt = float(spec.sim.dt_s)
    lid = topo.lidar
    mx = float(lid.mount_x)
    scan_period = 1.0 / lid.rate_hz
    t_max = time_limit(mission)
    parts = sim_parts(mission, seed)

    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3)]
    step_pool = Pool(streams[0], "normal", _STEP_BLOCK)
    scan_noise = Pool(streams[1], "normal", _SCAN_BLOCK)
    scan_uniform = Pool(streams[2], "uniform", _SCAN_BLOCK)

    # ---- the start: on the calibration node, heading along the first straight
    start = topo.node(spec.start.node)
    first = next((s for leg in mission.legs for s in leg.straights), None)
    h0 = math.radians(spec.start.heading_deg) if spec.start.heading_deg is not None else (
        first.heading if first is not None else 0.0)
    off0 = vs.initial_offset_m
    body = Body(vehicle_params(mission), start.x - off0 * math.sin(h0), start.y + off0 * math.cos(h0),
                h0 + math.radians(vs.initial_heading_error_deg))
    sensors = StepSensors(step_pool, dt=dt, odometer_noise=ss.odometer_noise,
                          gyro_noise=math.radians(ss.gyro_noise_deg_s), gyro_bias=math.radians(ss.gyro_bias_deg_s),
                          compass_noise=math.radians(ss.compass_noise_deg),
                          compass_bias=math.radians(ss.compass_bias_deg), block=_STEP_BLOCK)
    noise = EkfNoise(odometer=max(ss.odometer_noise, 1e-4), gyro=max(math.radians(ss.gyro_noise_deg_s), 1e-5),
                     compass=max(math.radians(ss.compass_noise_deg), 1e-4))
    scale_std = 0.02 if ls.estimate_odometer_scale else 0.0
    faults = build_faults(mission, parts.world.ids if parts.world is not None else tuple(mission.layout.ids),
                          parts.lidar, seed)
    truth = Truth(body, sensors, parts.lidar, noise=scan_noise, uniform=scan_uniform, mount_x=mx, faults=faults)
    handler = MismatchHandler(threshold=ls.mismatch_threshold_m, slow_speed=vs.slow_speed_mps,
                              max_fix_std=ls.max_fix_std_m, mount_x=mx, gate_chi2=ls.mismatch_gate_chi2)
    scans = ScanHandler(parts.localizer, parts.tracker.fresh(), handler, mount_x=mx, record=record_trace,
                        paper=ls.fix == "paper")
    recovery = scans.recovery = Recovery(global_localizer(mission) if ls.relocalize else None, enabled=ls.relocalize,
                                         max_slip=ls.max_slip_m, lost_after=ls.lost_after_refused, mount_x=mx,
                                         miss_prob=ss.miss_prob, clean=parts.localizer)
    t = 0.0
    calibrations: list[tuple[int, str, str, Calibration, float]] = []  # job, node, mode, result, speed
    if spec.start.case == "return_path":
        # arrives dead-reckoned, with the error of the file; calibrates on the move in the node's cell
        err = spec.start.pose_error_m or (0.0, 0.0)
        herr = math.radians(spec.start.heading_error_deg or 0.0)
        # it comes along the road at slow speed, one grid interval before the node
        approach = topo.lattice.spacing
        body.x -= approach * math.cos(h0)
        body.y -= approach * math.sin(h0)
        body.v = vs.slow_speed_mps
        est = PoseEKF((body.x + err[0], body.y + err[1], body.heading + herr), dt=dt, noise=noise,
                      pose_std=(max(0.05, math.hypot(*err)), max(math.radians(1.0), abs(herr))), scale_std=scale_std)
        corners = mission.start_corners
        scans.moving = MovingCalibration(_corner_localizer(mission, parts, corners, wide=True), len(corners),
                                         (start.x, start.y), 0.5 * topo.lattice.spacing, ls.calibration_scans, mx)
    else:
        est = PoseEKF((start.x, start.y, h0), dt=dt, noise=noise, pose_std=(0.01, math.radians(0.5)),
                      scale_std=scale_std)
        t = _calibrate_at_rest(mission, parts, truth, est, (start.x, start.y, h0), mx, t, calibrations, job=0,
                               node=start.id, tap=tap)
    next_scan = t

    # ---- the parts
    ctrl = RoadController(sch, spec, scan_period)
    drive: YawRateLoop | OpenDrive = (YawRateLoop(kp=vs.yaw_rate_kp, ki=vs.yaw_rate_ki_per_s, dt=dt,
                                                  i_max=math.radians(vs.turn_rate_deg_s))
                                      if vs.yaw_rate_loop else OpenDrive())
    score = Scorer(len(mission.legs), localizer=parts.localizer,
                   plan_array=parts.world.plan_index if parts.world is not None else None)
    trace = TraceRecorder() if record_trace else None
    deg = math.degrees
    log = FaultLog()
    kidnaps = {k.after_goal: k for k in spec.disturbance.kidnaps}
    stopped: dict[str, Any] | None = None
    if faults is not None:
        log.world(faults, parts.world)
    timed_out = False
    if calibrations and not calibrations[0][3].ok and not spec.start.assume_pose:
        # issue 23: a failed calibration at the start node ends the run (placement errors in the
        # world, a missing corner reflector) unless the mission says to go on from the node's pose
        cal = calibrations[0][3]
        stopped = {"reason": "calibration_failed", "lost": cal.reason, "at": [round(body.x, 4), round(body.y, 4)],
                   "alike": [], "fixes": cal.fixes, "scans": cal.scans}

    def hold(lc: LegCounters, li: int, road: Road | None, driving: bool) -> list[tuple[np.ndarray, np.ndarray]]:
        """Stop where it is and stand for ``calibration_scans`` scans: the standing scans' readings."""
        nonlocal t, next_scan, timed_out
        standing: list[tuple[np.ndarray, np.ndarray]] = []
        drive.reset()
        wc = 0.0  # both wheels stopped: no yaw-rate loop while it stands
        while len(standing) < ls.calibration_scans:
            if t >= t_max:
                timed_out = True
                return standing
            reading = truth.step(t, 0.0, wc)
            t += dt
            est.predict(*reading)
            if tap is not None:
                tap(t, body, reading, est)
            off = score.step(body.x, body.y, body.heading, est.x, est.y, road, lc)
            events = ""
            if t + 1e-9 >= next_scan:
                next_scan += scan_period
                sc = truth.scan(t)
                est.cycle()
                lc.scans += 1
                lc.no_fix += 1
                wv, ww = truth.encoders()
                if abs(wv) < 1e-6 and abs(ww) < 1e-6:  # the wheel encoders say it stands
                    standing.append((sc.ranges, sc.bearings))
                    events = "scan;standing" if record_trace else ""
            if trace is not None:
                trace.record(t, body.x, body.y, body.heading, est.x, est.y, est.heading, off,
                             road.offset(est.x, est.y) if (driving and road is not None) else math.nan, 0.0, wc,
                             ctrl.delta, "stop", li, events, deg(est.gyro_bias), deg(est.compass_bias), est.scale)
        return standing

    def relocalize(lc: LegCounters, li: int, road: Road | None, driving: bool) -> bool:
        """Lost: stop, localize globally from standing scans; True when the estimate was reset."""
        nonlocal stopped
        # the software knows it does not know its pose: the compass then corrects the heading, not
        # its bias, while it stands
        est.reset((est.x, est.y, est.heading), LOST_POSE_COV)
        standing = hold(lc, li, road, driving)
        if timed_out:
            return False
        assert recovery is not None
        ans = recovery.relocalize(standing)
        if ans.ok:
            est.reset(ans.pose, ans.cov)
            lc.reloc_ok += 1
            wrong = math.hypot(ans.pose[0] - body.x, ans.pose[1] - body.y) > WRONG_RESET_M
            lc.wrong_resets += wrong
            log.resolved(t, not wrong)
            if trace is not None:
                trace.add_event("relocalized")
            return True
        if ans.reason == "ambiguous":
            lc.reloc_ambiguous += 1
        stopped = {"reason": ans.reason, "lost": recovery.reason,
                   "at": [round(body.x, 4), round(body.y, 4)],
                   "alike": [[round(a[0], 4), round(a[1], 4), round(math.degrees(a[2]), 3)] for a in ans.alike]}
        log.resolved(t, False)
        if trace is not None:
            trace.add_event(f"safe_stop:{ans.reason}")
        return False

    def replan(li: int) -> bool:
        """The route from the node nearest the (relocalized) estimate through the goals of legs
        ``li`` on; False (a safe stop) when there is none."""
        nonlocal stopped
        node = min(topo.nodes, key=lambda n: (n.x - est.x) ** 2 + (n.y - est.y) ** 2)
        goals = [mission.legs[k].goal for k in range(li, len(mission.legs))]
        legs_new, problems = plan_legs(topo, node.id, goals)
        if problems or len(legs_new) != len(goals):
            stopped = {"reason": "no_route", "lost": "", "at": [round(body.x, 4), round(body.y, 4)], "alike": []}
            return False
        hop = hop_straight((est.x, est.y), (node.x, node.y), topo.road_width)
        for k, lg in enumerate(legs_new):
            route[li + k] = ((hop,) if (k == 0 and hop is not None) else ()) + lg.straights
        return True

    job = 0
    arriving = spec.start.case == "return_path"
    route: dict[int, tuple[Any, ...]] = {}  # straights replanned after a relocalization, by leg
    begun: dict[int, tuple[float, float]] = {}
    li = 0
    n_legs = len(mission.legs)
    while li < n_legs and stopped is None:
        leg = mission.legs[li]
        if li not in begun:
            if leg.job != job:
                # the next job starts where the last ended: the previous-target case, estimate carried over
                job = leg.job
                node = topo.node(leg.start)
                t = _calibrate_at_rest(mission, parts, truth, est, (node.x, node.y, est.heading), mx, t, calibrations,
                                       job=job, node=node.id, tap=tap)
                next_scan = t
            lc = score.begin_leg(li)
            begun[li] = (t, body.distance)
        lc = score.legs[li]
        t_leg0, d_leg0 = begun[li]
        lost = False
        road = None
        driving = False
        for straight in route.get(li, leg.straights):
            road = Road(straight)
            # --- turn on the spot to the straight's direction, then drive it
            for driving in (False, True):
                if not driving:
                    needed, corner = ctrl.turn_needed(road, est.heading)
                    if not needed or (arriving and not corner):
                        continue  # on the return path it is moving: the heading loop re-aligns it
                    lc.turns += corner
                arriving = False
                ctrl.begin(road, est.x, est.y, est.heading)
                on_road = road if driving else None
                while True:
                    if t >= t_max:
                        timed_out = True
                        break
                    # ---- the software's commands, from its estimate and the wheel encoders; the drive's
                    # yaw-rate loop
                    wheel_v, wheel_w = truth.encoders()
                    if driving:
                        vc = ctrl.speed(est.x, est.y, wheel_v, scans.slow)
                        if vc is None:
                            break
                        w_ref = ctrl.steer(est.heading)
                    else:
                        w_turn = ctrl.turn(est.heading, wheel_w)
                        if w_turn is None:
                            break
                        w_ref, vc = w_turn, 0.0
                    wc = drive.update(w_ref, est.rate)
                    # ---- the vehicle moves (truth); the step sensors read it; the estimator predicts
                    reading = truth.step(t, vc, wc)
                    t += dt
                    est.predict(*reading)
                    if tap is not None:
                        tap(t, body, reading, est)
                    if truth.slipped:
                        log.slip(t, faults)
                    off = score.step(body.x, body.y, body.heading, est.x, est.y, on_road, lc)
                    # ---- a lidar scan: fix, decision, and the road-centring correction
                    events = ""
                    if t + 1e-9 >= next_scan:
                        next_scan += scan_period
                        moving = scans.moving is not None and scans.moving.active
                        sc = truth.scan(t)
                        speed = truth.encoders()[0]  # the wheel encoders' speed
                        out = scans.handle(sc.ranges, sc.bearings, speed, est, lc)
                        lx, ly, _lh = truth.lidar_pose()
                        score.scan(out, sc.truth, sc.clean, sc.ranges, sc.bearings, body.x, body.y, lx, ly, lc)
                        events = out.events
                        action = out.decision.action
                        if log.pending and action in ("mismatch", "lost"):
                            log.detected(t)
                        if action == "reset" and log.pending:
                            log.resolved(t, math.hypot(est.x - body.x, est.y - body.y) <= WRONG_RESET_M)
                        if moving and not scans.moving.active:  # type: ignore[union-attr]
                            calibrations.append((job, start.id, "on_the_move", scans.moving.result,  # type: ignore
                                                 scans.moving.speed))  # type: ignore[union-attr]
                        if action == "lost":
                            lost = True
                        elif driving and not ctrl.on_scan(out.prior, out.fix_pose, out.fix,
                                                          (est.x, est.y, est.heading), speed):
                            lc.kalman_rejected += 1
                            if record_trace:
                                events += ";kalman_reject"
                    if trace is not None:
                        trace.record(t, body.x, body.y, body.heading, est.x, est.y, est.heading, off,
                                     road.offset(est.x, est.y) if driving else math.nan, vc, wc, ctrl.delta,
                                     "drive" if driving else "turn", li, events, deg(est.gyro_bias),
                                     deg(est.compass_bias), est.scale)
                    if lost:
                        break
                if timed_out or lost:
                    break
            if timed_out or lost:
                break
        if lost and not timed_out:
            # lost: stop, localize globally standing; go on from the nearest node, or stop safely
            if relocalize(lc, li, road, driving) and replan(li):
                drive.reset()
                continue
        goal = topo.node(leg.goal)
        lc.final_error = math.hypot(body.x - goal.x, body.y - goal.y)
        lc.reached = (not timed_out) and stopped is None and lc.final_error <= spec.sim.goal_tolerance_m
        lc.time = t - t_leg0
        lc.distance = body.distance - d_leg0
        if trace is not None and stopped is None:
            trace.add_event(f"goal {leg.goal}")
        if timed_out or stopped is not None:
            break
        kd = kidnaps.pop(li + 1, None)
        if kd is not None:
            # carried while stopped after this goal
            log.kidnap(t, (body.x, body.y), kd.announced)
            truth.carry((kd.to[0], kd.to[1], math.radians(kd.to[2])))
            if trace is not None:
                trace.add_event("kidnapped")
            if kd.announced and recovery is not None and recovery.enabled and li + 1 < n_legs:
                # the software is told its pose is unknown: it localizes globally before it goes on
                nxt = score.legs[li + 1]
                nxt.lost_events += 1
                recovery.reason = "announced kidnap"
                log.detected(t)
                score.begin_leg(li + 1)
                begun[li + 1] = (t, body.distance)
                if not (relocalize(nxt, li + 1, None, False) and replan(li + 1)):
                    g = topo.node(mission.legs[li + 1].goal)
                    nxt.final_error = math.hypot(body.x - g.x, body.y - g.y)
                    nxt.time = 0.0
                    break
                drive.reset()
        li += 1
    if scans.moving is not None and scans.moving.active:
        calibrations.append((0, start.id, "on_the_move",
                             Calibration(False, est.x, est.y, est.heading, scans.moving.tried, 0,
                                         "the run ended before the calibration", scans.moving.seen,
                                         scans.moving.corners), scans.moving.speed))

    goal_id = mission.legs[-1].goal if mission.legs else topo.node(spec.start.node).id
    gnode = topo.node(goal_id)
    final_err = math.hypot(body.x - gnode.x, body.y - gnode.y)
    reached = (not timed_out) and stopped is None and all(lc.reached for lc in score.legs)
    if not mission.legs:
        reached = final_err <= spec.sim.goal_tolerance_m
    off_a, head_a, str_a = np.asarray(score.offsets), np.asarray(score.headings), np.asarray(score.straight, bool)
    leg_start = score.leg_start
    bounds = [*leg_start, len(off_a)]
    legs = tuple(LegResult.from_counts(leg, lc, *leg_figures(off_a, head_a, str_a, bounds[k], bounds[k + 1]))
                 for k, (leg, lc) in enumerate(zip(mission.legs[:len(leg_start)], score.legs)))
    legs += tuple(LegResult.from_counts(leg, lc, *leg_figures(off_a, head_a, str_a, 0, 0))
                  for leg, lc in zip(mission.legs[len(leg_start):], score.legs[len(leg_start):]))
    std = est.std()
    estimator = Estimate(math.degrees(est.gyro_bias), math.degrees(est.compass_bias), est.scale,
                         math.degrees(float(std[3])), math.degrees(float(std[4])), float(std[5]))
    calib_records = tuple(CalibrationRecord(j, n, mode, c, v) for j, n, mode, c, v in calibrations)
    first_cal = calib_records[0].result if calib_records else Calibration(False, est.x, est.y, est.heading, 0, 0,
                                                                         "no calibration")
    return RunResult.build(
        mission=mission, seed=seed, scheme=sch, reached=reached, on_road=not score.off_road, timed_out=timed_out,
        sim_time_s=t, distance_m=body.distance, final_error=final_err, steps=score.steps, calibration=first_cal,
        offsets=off_a, headings=head_a, straight=str_a, est_rms=score.position_rms, legs=legs, counts=score.legs,
        trace=trace.trace() if trace is not None else None,
        limit_corrections=ctrl.limit.corrections, pid_saturated=ctrl.pid.saturated,
        wall_time_s=time.perf_counter() - t_wall, estimator=estimator, calibrations=calib_records,
        fix_mode=ls.fix, yaw_rate_loop=vs.yaw_rate_loop,
        world=parts.world.summary() if parts.world is not None else None,
        edge_guard=ls.edge_guard, faults=tuple(log.finish(reached and not score.off_road and stopped is None)),
        stopped=stopped,
    )


def _corner_localizer(mission: Mission, parts: _Parts, corners: np.ndarray, *, wide: bool = False) -> Localizer | None:
    """A localizer over the start node's corner reflectors, cached on the mission. ``wide``: its
    association gate is half the grid spacing (a dead-reckoned pose on the return path)."""
    ckey = ("corner_localizer", tuple(corners.tolist()), wide)
    loc = mission.cache.get(ckey)
    if loc is None and len(corners) >= 2:
        loc = make_corner_localizer(parts.localizer, corners)
        if wide:
            full = parts.localizer
            loc = Localizer(full.xy[np.asarray(corners, dtype=np.int64)], range_std_m=full.range_std,
                            bearing_std_rad=full.bearing_std, max_range_m=full.max_range,
                            prior_position_gate_m=0.45 * mission.topo.lattice.spacing)
        mission.cache[ckey] = loc
    return loc


def _calibrate_at_rest(mission: Mission, parts: _Parts, truth: Truth, est: PoseEKF,
                       node_pose: tuple[float, float, float], mx: float, t: float,
                       out: list[tuple[int, str, str, Calibration, float]], *, job: int, node: str,
                       tap: Any = None) -> float:
    """The at-rest calibration on a calibration node (the charger, the previous target): the pose
    from the node's corner reflectors, and, standing still, the gyro bias (its mean) and the
    compass bias (its mean against the calibrated heading). Returns the time after it."""
    ls = mission.spec.localization
    n_scans = ls.calibration_scans
    scan_period = 1.0 / mission.topo.lidar.rate_hz
    duration = n_scans * scan_period
    topo = mission.topo
    nid = topo.node(node)
    corners = mission.corners_of(node)
    calib = calibrate(parts.localizer, node_pose, mx, lambda: _readings(truth.scan(t)), n_scans,
                      corners=corners, corner_localizer=_corner_localizer(mission, parts, corners))
    steps = max(1, int(round(duration / truth.sensors.dt)))
    gyro = comp = 0.0
    for k in range(steps):
        _odo, g, c = truth.stand()
        gyro += g
        comp += math.remainder(c - calib.heading, 2 * math.pi)
        if tap is not None:  # standing still: the readings, and the estimate before the calibration
            tap(t + (k + 1) * duration / steps, truth.body, (_odo, g, c), None)
    n = est.noise
    if calib.ok or calib.fixes:
        est.reset((calib.x, calib.y, calib.heading), (0.002**2, 0.0, 0.0, 0.002**2, 0.0, math.radians(0.05) ** 2))
    est.stationary(gyro / steps, n.gyro**2 / steps + 1e-12, calib.heading + comp / steps, n.compass**2 / steps,
                   (calib.heading, math.radians(0.03) ** 2))
    est.rate = 0.0
    out.append((job, nid.id, "at_rest", calib, 0.0))
    return t + duration


def _readings(sc: Any) -> tuple[np.ndarray, np.ndarray]:
    """What crosses from a truth scan to the software: its ranges and bearings."""
    return sc.ranges, sc.bearings


def hop_straight(at: tuple[float, float], node: tuple[float, float], width: float) -> Straight | None:
    """The short straight from where the AGV stands (relocalized) to the node it goes on from:
    along the axis of the larger difference (roads are axis-parallel), None when it is there."""
    dx, dy = node[0] - at[0], node[1] - at[1]
    if math.hypot(dx, dy) < 0.02:
        return None
    if abs(dx) >= abs(dy):
        a = (at[0], node[1])
        heading = 0.0 if dx >= 0 else math.pi
    else:
        a = (node[0], at[1])
        heading = math.pi / 2 if dy >= 0 else -math.pi / 2
    return Straight(a, node, heading, width, ())


def global_localizer(mission: Mission) -> Any:
    """The software's global localizer over its own map (the plan), cached on the mission; None
    when the localizer package has none."""
    key = "global_localizer"
    if key not in mission.cache:
        try:
            from reflectorcli.localize import GlobalLocalizer
        except ImportError:
            mission.cache[key] = None
        else:
            mission.cache[key] = GlobalLocalizer.from_layout(mission.layout, mission.topo.lidar, topo=mission.topo)
    return mission.cache[key]
