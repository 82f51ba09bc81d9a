"""What a run returns: tracking and localization figures per leg and for the mission, the trace.

:class:`RunResult` is a frozen result object (the python-control habit: simulation returns data,
reports read it). :meth:`RunResult.summary` is the ``run --json`` object of CONTRACT.md, with
extra fields (seed, per-leg figures, calibration, counts).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from reflectorcli.units import json_float

if TYPE_CHECKING:  # pragma: no cover
    from .agv.estimator import Calibration
    from .mission import Leg, Mission
    from .counters import LegCounters

__all__ = ["Tracking", "LegResult", "RunResult", "Trace", "TraceRecorder", "tracking_figures", "leg_figures"]


def _rms(sum2: float, n: int) -> float:
    return math.sqrt(sum2 / n) if n else math.nan


_r = json_float


@dataclass(frozen=True)
class Tracking:
    """Cross-track figures over the driving steps (metres, degrees)."""

    cross_track_rms_m: float
    cross_track_max_m: float
    cross_track_p95_m: float
    straight_mean_m: float
    straight_rms_m: float
    heading_rms_deg: float
    samples: int

    def as_dict(self) -> dict[str, Any]:
        return {
            "cross_track_rms_m": _r(self.cross_track_rms_m),
            "cross_track_max_m": _r(self.cross_track_max_m),
            "cross_track_p95_m": _r(self.cross_track_p95_m),
            "straight_mean_m": _r(self.straight_mean_m),
            "straight_rms_m": _r(self.straight_rms_m),
            "heading_rms_deg": _r(self.heading_rms_deg),
        }


def tracking_figures(off: NDArray[np.float64], head: NDArray[np.float64], straight: NDArray[np.bool_]) -> Tracking:
    """RMS, max and 95th percentile of ``|offset|``; mean and RMS of the offset on straights
    (away from the first and last metre of each straight); RMS heading error."""
    if len(off) == 0:
        return Tracking(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0)
    a = np.abs(off)
    st = off[straight] if straight.any() else off
    return Tracking(
        float(np.sqrt(np.mean(off * off))), float(a.max()), float(np.percentile(a, 95)),
        float(st.mean()), float(np.sqrt(np.mean(st * st))),
        math.degrees(float(np.sqrt(np.mean(head * head)))), int(len(off)),
    )


def leg_figures(off: NDArray[np.float64], head: NDArray[np.float64], straight: NDArray[np.bool_],
                start: int, stop: int) -> tuple[Tracking]:
    """Tracking figures of the driving samples ``start:stop`` (one leg's)."""
    return (tracking_figures(off[start:stop], head[start:stop], straight[start:stop]),)


@dataclass(frozen=True)
class LegResult:
    """One leg: from the start (or the previous goal) to the next goal."""

    index: int
    start: str
    goal: str
    route_m: float
    #: turns on the spot made in the leg (at its start and at corners)
    turns: int
    reached: bool
    on_road: bool
    time_s: float
    distance_m: float
    final_position_error_m: float
    tracking: Tracking
    scans: int
    fixes: int
    no_fix: int
    fix_rms_m: float
    false_returns: int
    false_rejected: int
    false_used: int
    kalman_rejected: int
    mismatch_events: int
    slowdowns: int
    recalibrations: int

    @classmethod
    def from_counts(cls, leg: Leg, c: LegCounters, tracking: Tracking) -> LegResult:
        return cls(
            index=leg.index, start=leg.start, goal=leg.goal, route_m=leg.length,
            turns=int(c.turns), reached=bool(c.reached), on_road=bool(c.on_road),
            time_s=float(c.time), distance_m=float(c.distance),
            final_position_error_m=float(c.final_error), tracking=tracking, scans=c.scans,
            fixes=c.fixes, no_fix=c.no_fix,
            fix_rms_m=math.sqrt(c.fix_err2 / c.fixes) if c.fixes else math.nan,
            false_returns=c.false_returns, false_rejected=c.false_rejected, false_used=c.false_used,
            kalman_rejected=c.kalman_rejected, mismatch_events=c.mismatch_events,
            slowdowns=c.slowdowns, recalibrations=c.recalibrations,
        )

    def as_dict(self) -> dict[str, Any]:
        return {
            "leg": self.index, "from": self.start, "to": self.goal, "route_m": _r(self.route_m, 3),
            "turns": self.turns, "reached_goal": self.reached, "on_road": self.on_road,
            "time_s": _r(self.time_s, 3), "distance_m": _r(self.distance_m, 4),
            "final_position_error_m": _r(self.final_position_error_m),
            "tracking": self.tracking.as_dict(),
            "localization": {
                "scans": self.scans, "fixes": self.fixes, "no_fix": self.no_fix,
                "fix_rms_m": _r(self.fix_rms_m), "false_returns": self.false_returns,
                "false_rejected": self.false_rejected, "false_used": self.false_used,
                "kalman_rejected": self.kalman_rejected, "mismatch_events": self.mismatch_events,
                "slowdowns": self.slowdowns, "recalibrations": self.recalibrations,
            },
        }


@dataclass(frozen=True)
class Trace:
    """Per-step record of a run (truth, estimate, offset, command, events), column arrays."""

    COLUMNS: ClassVar[tuple[str, ...]] = (
        "t_s", "x_m", "y_m", "heading_rad", "est_x_m", "est_y_m", "est_heading_rad", "offset_m",
        "est_offset_m", "v_cmd_mps", "w_cmd_rad_s", "correction_rad", "phase", "leg", "events",
        "est_gyro_bias_deg_s", "est_compass_bias_deg", "est_odometer_scale",
    )
    columns: dict[str, np.ndarray]

    @classmethod
    def from_lists(cls, lists: dict[str, list[Any]]) -> Trace:
        cols: dict[str, np.ndarray] = {}
        for k in cls.COLUMNS:
            if k in ("phase", "events"):
                cols[k] = np.array(lists[k], dtype=object)
            elif k == "leg":
                cols[k] = np.array(lists[k], dtype=np.int64)
            else:
                cols[k] = np.array(lists[k], dtype=float)
        return cls(cols)

    def __len__(self) -> int:
        return len(self.columns["t_s"])

    def __getitem__(self, key: str) -> np.ndarray:
        return self.columns[key]

    def to_csv(self) -> str:
        """CSV text, one row per step; numbers with fixed precision (byte-stable)."""
        buf = io.StringIO()
        out = csv.writer(buf, lineterminator="\n")
        out.writerow(self.COLUMNS)
        c = self.columns
        fmt = {k: ("{:.4f}" if k == "t_s" else "{:.6f}") for k in self.COLUMNS}
        for i in range(len(self)):
            row = []
            for k in self.COLUMNS:
                v = c[k][i]
                if k in ("phase", "events"):
                    row.append(str(v))
                elif k == "leg":
                    row.append(str(int(v)))
                else:
                    fv = float(v)
                    row.append("" if not math.isfinite(fv) else fmt[k].format(fv + 0.0))
            out.writerow(row)
        return buf.getvalue()


@dataclass(frozen=True)
class Estimate:
    """The estimator's final bias and scale estimates, with their standard deviations."""

    gyro_bias_deg_s: float
    compass_bias_deg: float
    odometer_scale: float
    gyro_bias_std_deg_s: float
    compass_bias_std_deg: float
    odometer_scale_std: float

    def as_dict(self) -> dict[str, Any]:
        return {"gyro_bias_deg_s": _r(self.gyro_bias_deg_s), "compass_bias_deg": _r(self.compass_bias_deg),
                "odometer_scale": _r(self.odometer_scale),
                "std": {"gyro_bias_deg_s": _r(self.gyro_bias_std_deg_s), "compass_bias_deg": _r(self.compass_bias_std_deg),
                        "odometer_scale": _r(self.odometer_scale_std)}}


@dataclass(frozen=True)
class CalibrationRecord:
    """One calibration of a run: at rest on the start node (charger, previous target, each
    later job's start) or on the move (return path)."""

    job: int
    node: str
    mode: str
    result: Calibration
    #: the highest speed at which a fix of the calibration was taken (0 at rest)
    speed_mps: float

    def as_dict(self) -> dict[str, Any]:
        c = self.result
        return {"job": self.job, "node": self.node, "mode": self.mode, "ok": c.ok, "fixes": c.fixes, "scans": c.scans,
                "corners_seen": c.corners_seen, "corners": c.corners, "speed_mps": _r(self.speed_mps, 4),
                "reason": c.reason}


class TraceRecorder:
    """Collects the :class:`Trace` columns step by step."""

    def __init__(self) -> None:
        self.lists: dict[str, list[Any]] = {k: [] for k in Trace.COLUMNS}
        self._appends = [self.lists[k].append for k in Trace.COLUMNS]

    def record(self, *row: Any) -> None:
        """One step, the values in the order of :attr:`Trace.COLUMNS`."""
        for append, v in zip(self._appends, row):
            append(v)

    def add_event(self, event: str) -> None:
        """Append ``event`` to the last step's events (a goal reached)."""
        ev = self.lists["events"]
        if ev:
            ev[-1] = (ev[-1] + ";" if ev[-1] else "") + event

    def trace(self) -> Trace:
        return Trace.from_lists(self.lists)


@dataclass(frozen=True)
class RunResult:
    """One simulated mission."""

    mission: str
    seed: int
    scheme: str
    ok: bool
    reached_goal: bool
    on_road: bool
    timed_out: bool
    sim_time_s: float
    wall_time_s: float
    distance_m: float
    steps: int
    final_position_error_m: float
    tracking: Tracking
    position_rms_m: float
    fixes: int
    scans: int
    no_fix: int
    fix_rms_m: float
    false_returns: int
    false_rejected: int
    false_used: int
    kalman_rejected: int
    mismatch_events: int
    slowdowns: int
    recalibrations: int
    limit_corrections: int
    pid_saturated: int
    #: the paper's two-reflector fix beside the full fix, on every 10th fixed scan: how many
    #: were tried and succeeded, and both fixes' RMS lidar position error on those scans
    paper_scans: int
    paper_fixes: int
    paper_fix_rms_m: float
    full_fix_rms_same_scans_m: float
    calibration: Calibration
    legs: tuple[LegResult, ...]
    overrides: tuple[tuple[str, Any], ...]
    trace: Trace | None = None
    estimator: Estimate | None = None
    calibrations: tuple[CalibrationRecord, ...] = ()
    #: what the AGV navigated on: "full" or "paper"
    fix_mode: str = "full"
    paper_unavailable: int = 0
    fixes_gated: int = 0
    yaw_rate_loop: bool = True
    #: the goals of each job, when the mission chains jobs
    jobs: tuple[tuple[str, ...], ...] | None = None
    # ---- world (reflectorcli.sim.world): what the lidar saw, and what the plan cost
    #: scans whose fix used a wrong reflector (a false return, a shiny spot, another reflector)
    wrong_associations: int = 0
    #: the world's counts (moved, missing, shiny, ...), None when not simulated
    world: dict[str, Any] | None = None
    # ---- rule 5's edges: biased returns, the fixes that used one, what the edge guard left out
    edge_returns: int = 0
    edge_fixes: int = 0
    edge_guarded: int = 0
    edge_guard: bool = True
    fix_outliers: int = 0
    fix_max_m: float = math.nan
    # ---- faults (issue 20): lost events, relocalizations, wrong resets, the fault table, a safe stop
    lost_events: int = 0
    reloc_ok: int = 0
    reloc_ambiguous: int = 0
    wrong_resets: int = 0
    resets_refused: int = 0
    faults: tuple[dict[str, Any], ...] = ()
    #: why and where the AGV stopped safely (None: it did not)
    stopped: dict[str, Any] | None = None

    @classmethod
    def build(cls, *, mission: Mission, seed: int, scheme: str, reached: bool, on_road: bool, timed_out: bool,
              sim_time_s: float, distance_m: float, final_error: float, steps: int, calibration: Calibration,
              offsets: NDArray[np.float64], headings: NDArray[np.float64], straight: NDArray[np.bool_],
              est_rms: float, legs: tuple[LegResult, ...], counts: list[LegCounters],
              trace: Trace | None, limit_corrections: int, pid_saturated: int, wall_time_s: float,
              estimator: Estimate | None = None, calibrations: tuple[CalibrationRecord, ...] = (),
              fix_mode: str = "full", yaw_rate_loop: bool = True,
              world: dict[str, Any] | None = None, edge_guard: bool = True,
              faults: tuple[dict[str, Any], ...] = (), stopped: dict[str, Any] | None = None) -> RunResult:
        def total(k: str) -> int:
            return int(sum(getattr(c, k) for c in counts))

        fixes = total("fixes")
        fix_err2 = sum(c.fix_err2 for c in counts)
        return cls(
            mission=mission.name, seed=seed, scheme=scheme, ok=bool(reached and on_road), reached_goal=bool(reached),
            on_road=bool(on_road), timed_out=timed_out, sim_time_s=sim_time_s, wall_time_s=wall_time_s,
            distance_m=distance_m, steps=steps, final_position_error_m=final_error,
            tracking=tracking_figures(offsets, headings, straight),
            position_rms_m=est_rms,
            fixes=fixes, scans=total("scans"), no_fix=total("no_fix"),
            fix_rms_m=math.sqrt(fix_err2 / fixes) if fixes else math.nan,
            false_returns=total("false_returns"), false_rejected=total("false_rejected"),
            false_used=total("false_used"), kalman_rejected=total("kalman_rejected"),
            mismatch_events=total("mismatch_events"), slowdowns=total("slowdowns"),
            recalibrations=total("recalibrations"), limit_corrections=limit_corrections,
            paper_scans=total("paper_scans"), paper_fixes=total("paper_fixes"),
            paper_fix_rms_m=_rms(sum(c.paper_err2 for c in counts), total("paper_fixes")),
            full_fix_rms_same_scans_m=_rms(sum(c.full_err2 for c in counts), total("paper_fixes")),
            pid_saturated=pid_saturated, calibration=calibration, legs=legs, overrides=mission.overrides,
            trace=trace, estimator=estimator, calibrations=calibrations, fix_mode=fix_mode,
            paper_unavailable=total("paper_unavailable"), fixes_gated=total("fixes_gated"), yaw_rate_loop=yaw_rate_loop,
            jobs=tuple(tuple(j) for j in mission.spec.jobs) if mission.spec.jobs is not None else None,
            wrong_associations=total("wrong_associations"), world=world,
            edge_returns=total("edge_returns"), edge_fixes=total("edge_fixes"), edge_guarded=total("edge_guarded"),
            edge_guard=edge_guard, fix_outliers=total("fix_outliers"),
            fix_max_m=math.sqrt(max(c.fix_err_max2 for c in counts)) if fixes else math.nan,
            lost_events=total("lost_events"), reloc_ok=total("reloc_ok"), reloc_ambiguous=total("reloc_ambiguous"),
            wrong_resets=total("wrong_resets"), resets_refused=total("resets_refused"), faults=faults,
            stopped=stopped,
        )

    def summary(self) -> dict[str, Any]:
        """The ``run --json`` object of CONTRACT.md, plus ``seed``, ``legs`` and other extras."""
        return {
            "mission": self.mission,
            "reached_goal": self.reached_goal,
            "on_road": self.on_road,
            "scheme": self.scheme,
            "sim_time_s": _r(self.sim_time_s, 4),
            "wall_time_s": _r(self.wall_time_s, 4),
            "distance_m": _r(self.distance_m, 4),
            "tracking": self.tracking.as_dict(),
            "localization": {
                "fixes": self.fixes,
                "position_rms_m": _r(self.position_rms_m),
                "false_rejected": self.false_rejected,
                "mismatch_events": self.mismatch_events,
                "recalibrations": self.recalibrations,
                "slowdowns": self.slowdowns,
                "scans": self.scans,
                "no_fix": self.no_fix,
                "fix_rms_m": _r(self.fix_rms_m),
                "false_returns": self.false_returns,
                "false_used": self.false_used,
                "kalman_rejected": self.kalman_rejected,
                "paper_fix": {"scans": self.paper_scans, "fixes": self.paper_fixes,
                              "rms_m": _r(self.paper_fix_rms_m), "full_fix_rms_m": _r(self.full_fix_rms_same_scans_m)},
                "fix": self.fix_mode,
                "paper_unavailable": self.paper_unavailable,
                "fixes_gated": self.fixes_gated,
                "wrong_associations": self.wrong_associations,
                "fix_max_m": _r(self.fix_max_m),
                "fix_outliers": self.fix_outliers,
                "edge_returns": {"seen": self.edge_returns, "fixes_using": self.edge_fixes,
                                 "guard": self.edge_guard, "guarded": self.edge_guarded},
                "lost_events": self.lost_events,
                "relocalizations": {"ok": self.reloc_ok, "ambiguous": self.reloc_ambiguous},
                "wrong_resets": self.wrong_resets,
                "resets_refused": self.resets_refused,
            },
            "final_position_error_m": _r(self.final_position_error_m),
            "world": self.world,
            "estimator": self.estimator.as_dict() if self.estimator is not None else None,
            "yaw_rate_loop": self.yaw_rate_loop,
            "ok": self.ok,
            "seed": self.seed,
            "timed_out": self.timed_out,
            "steps": self.steps,
            "calibration": {"ok": self.calibration.ok, "fixes": self.calibration.fixes,
                            "scans": self.calibration.scans, "corners_seen": self.calibration.corners_seen,
                            "corners": self.calibration.corners, "reason": self.calibration.reason,
                            "mode": self.calibrations[0].mode if self.calibrations else None,
                            "each": [c.as_dict() for c in self.calibrations]},
            "overrides": {k: v for k, v in self.overrides},
            "legs": [leg.as_dict() for leg in self.legs],
            **({"jobs": self.job_rows()} if self.jobs is not None else {}),
            "faults": [dict(f) for f in self.faults],
            "stopped": self.stopped,
        }

    def job_rows(self) -> list[dict[str, Any]]:
        """One row per chained job: its goals, whether each was reached on the road, and how it
        was calibrated."""
        rows: list[dict[str, Any]] = []
        k = 0
        for ji, goals in enumerate(self.jobs or ()):
            legs = self.legs[k:k + len(goals)]
            k += len(goals)
            cal = next((c for c in self.calibrations if c.job == ji), None)
            rows.append({
                "job": ji, "goals": list(goals),
                "reached_goal": bool(legs) and len(legs) == len(goals) and all(leg.reached for leg in legs),
                "on_road": all(leg.on_road for leg in legs),
                "time_s": _r(sum(leg.time_s for leg in legs), 3),
                "distance_m": _r(sum(leg.distance_m for leg in legs), 4),
                "final_position_error_m": _r(legs[-1].final_position_error_m) if legs else None,
                "calibration": cal.mode if cal is not None else None,
                "calibration_ok": cal.result.ok if cal is not None else None,
            })
        return rows
