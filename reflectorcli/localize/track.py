"""Tracking through a recording as an AGV would (``scan --map``, issue 25).

Per frame, with the lidar pose ``L``, the base pose ``B = L - mount`` and the ``map -> odom``
correction ``M = B (+) odom^-1`` kept from the last kept fix:

1. **Prediction**: ``L_pred = M (+) odom(t) (+) mount`` when the recording has odometry
   (``/odom``, else ``odom -> base_link`` on ``/tf``; the mount from ``/tf_static``), else the
   last fix. The first prediction is ``--prior``, else the first ``map -> odom`` of ``/tf``
   composed with the odometry, else there is none.
2. **Tracking fix**: :meth:`Localizer.locate` with ``L_pred`` as prior (association gated below
   half the reflector spacing, weighted least squares, its refusals).
3. **Anchoring**: a track is *anchored* once a global localization (:class:`GlobalLocalizer`)
   has answered a unique pose agreeing with it (0.25 m, 10 deg), or has reset it. Until then
   every tracking fix is checked globally: kept when the global answer agrees, replaced when the
   global answer is a different unique pose, refused (``reason "ambiguous"``) when the global
   check finds the scan ambiguous - a prior one spacing (or 90 deg) off yields a consistent but
   wrong tracking fix that only this check can catch. An anchored track keeps its tracking fixes
   (odometry carries it from one to the next, well within the association gate).
4. **Fallback**: a refused tracking fix (or no prediction) falls back to global localization;
   its unique answer resets the track (mode ``global``). A track stays anchored while
   odometry carries it less than :data:`ANCHOR_TRAVEL_M` since the last kept fix (without
   odometry: one refused frame).
5. **Backward pass** (the recording is offline): from every kept fix, the refused frames before
   it are tracked backwards the same way (odometry, the tracking localizer's gate), so a drive
   that starts on a periodic stretch is located from its first frame once a later frame anchors
   it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reflectorcli.geometry.angles import wrap_angle
from reflectorcli.localize.globalloc import GlobalLocalizer, GlobalResult
from reflectorcli.localize.localizer import Localizer

__all__ = ["ANCHOR_TRAVEL_M", "FramePose", "track"]

#: an anchored track whose odometry carried it this far without a kept fix must be anchored again
ANCHOR_TRAVEL_M = 10.0

Pose = tuple[float, float, float]


@dataclass(frozen=True)
class FramePose:
    """The lidar's pose in one frame (``scan --json`` ``poses``): ``mode`` is ``"tracking"`` or
    ``"global"`` (how it was located, or for a refusal, which step refused last); ``reason``
    None when ok."""

    frame: int
    t: float
    ok: bool
    pose: Pose | None
    std_m: float | None
    mode: str
    reason: str | None


def _compose(a: Pose, b: Pose) -> Pose:
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], float(wrap_angle(a[2] + b[2])))


def _inverse(a: Pose) -> Pose:
    c, s = math.cos(a[2]), math.sin(a[2])
    return (-(c * a[0] + s * a[1]), s * a[0] - c * a[1], float(wrap_angle(-a[2])))


def _same(p: Pose, q: Pose) -> bool:
    return math.hypot(p[0] - q[0], p[1] - q[1]) <= 0.25 and abs(float(wrap_angle(p[2] - q[2]))) <= math.radians(10)


def track(loc: Localizer, gl: GlobalLocalizer, scans: Sequence[tuple[NDArray[np.float64], NDArray[np.float64]]],
          times: NDArray[np.float64], *, odom: NDArray[np.float64] | None = None,
          mount: Pose = (0.0, 0.0, 0.0), prior: Pose | None = None, map_odom: Pose | None = None,
          miss_prob: float = 0.0) -> list[FramePose]:
    """Locate every frame (``scans[k] = (ranges, bearings)`` at ``times[k]``); ``odom (S, 3)`` the
    base's odom pose at each frame (NaN rows or None: no odometry); ``prior`` the lidar's pose
    before the first frame; ``map_odom`` the first ``map -> odom`` (used without ``prior``)."""
    has_odom = odom is not None and bool(np.isfinite(odom).all())
    inv_mount = _inverse(mount)
    corr: Pose | None = None  # map -> odom
    last: Pose | None = None  # the last lidar pose (kept or carried), without odometry
    if prior is not None:
        if has_odom:
            assert odom is not None
            corr = _compose(_compose(prior, inv_mount), _inverse(tuple(float(v) for v in odom[0])))  # type: ignore[arg-type]
        last = prior
    elif map_odom is not None and has_odom:
        corr = map_odom
    anchored = False
    travel = 0.0
    refused_run = 0
    out: list[FramePose] = []
    prev_odom: Pose | None = None
    for k, (r, b) in enumerate(scans):
        t = float(times[k])
        o: Pose | None = tuple(float(v) for v in odom[k]) if has_odom and odom is not None else None  # type: ignore[assignment]
        if o is not None and prev_odom is not None:
            travel += math.hypot(o[0] - prev_odom[0], o[1] - prev_odom[1])
        prev_odom = o
        pred: Pose | None = None
        if corr is not None and o is not None:
            pred = _compose(_compose(corr, o), mount)
        elif last is not None:
            pred = last
        if anchored and ((has_odom and travel > ANCHOR_TRAVEL_M) or (not has_odom and refused_run > 1)):
            anchored = False
        kept: tuple[Pose, float | None, str] | None = None
        reason: str | None = None
        mode = "tracking"
        g: GlobalResult | None = None
        if pred is not None:
            f = loc.locate(pred, r, b)
            if f.ok:
                fp: Pose = (f.x, f.y, f.heading)
                if anchored:
                    kept = (fp, f.std_m, "tracking")
                else:
                    g = gl.localize(r, b, miss_prob=miss_prob)
                    if g.ok and g.pose is not None:
                        kept = (fp, f.std_m, "tracking") if _same(g.pose, fp) else (g.pose, g.std_m, "global")
                    else:
                        reason = g.reason
                        last = fp  # carried, not kept: the track goes on from it
                        if o is not None:
                            corr = _compose(_compose(fp, inv_mount), _inverse(o))
            else:
                reason = f.reason
        if kept is None and g is None:
            g = gl.localize(r, b, miss_prob=miss_prob)
            mode = "global"
            if g.ok and g.pose is not None:
                kept = (g.pose, g.std_m, "global")
            else:
                reason = g.reason
        if kept is not None:
            p, std, mode = kept
            anchored = True
            travel = 0.0
            refused_run = 0
            last = p
            if o is not None:
                corr = _compose(_compose(p, inv_mount), _inverse(o))
            out.append(FramePose(k, t, True, p, std, mode, None))
        else:
            refused_run += 1
            out.append(FramePose(k, t, False, None, None, mode, reason))
    _backward(loc, scans, odom if has_odom else None, mount, out)
    return out


def _backward(loc: Localizer, scans: Sequence[tuple[NDArray[np.float64], NDArray[np.float64]]],
              odom: NDArray[np.float64] | None, mount: Pose, out: list[FramePose]) -> None:
    """The second pass: from every kept fix back through the refused frames before it, as the
    forward pass tracks an anchored track (odometry carries the pose, the tracking localizer fixes
    it; without odometry from the next fix, one frame at a time). A recording is then located from
    its start when a unique frame comes later; live, the AGV would have waited for it."""
    inv_mount = _inverse(mount)
    for a in range(len(out) - 1, 0, -1):
        if not out[a].ok or out[a - 1].ok:
            continue
        pa = out[a].pose
        assert pa is not None
        nxt: Pose = pa
        corr = _compose(_compose(pa, inv_mount), _inverse(_row(odom, a))) if odom is not None else None
        travel = 0.0
        for k in range(a - 1, -1, -1):
            if out[k].ok:
                break
            if odom is not None and corr is not None:
                travel += math.hypot(*(odom[k, :2] - odom[k + 1, :2]))
                if travel > ANCHOR_TRAVEL_M:
                    break
                pred = _compose(_compose(corr, _row(odom, k)), mount)
            else:
                pred = nxt
            r, b = scans[k]
            f = loc.locate(pred, r, b)
            if not f.ok:
                if odom is None:
                    break
                continue
            fp: Pose = (f.x, f.y, f.heading)
            out[k] = FramePose(k, out[k].t, True, fp, f.std_m, "tracking", None)
            nxt = fp
            travel = 0.0
            if odom is not None:
                corr = _compose(_compose(fp, inv_mount), _inverse(_row(odom, k)))


def _row(a: NDArray[np.float64] | None, k: int) -> Pose:
    assert a is not None
    return (float(a[k, 0]), float(a[k, 1]), float(a[k, 2]))
