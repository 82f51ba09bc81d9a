"""Reflector extraction from lidar sweeps (:func:`extract_reflectors`, :func:`scan_log`), per frame:

1. **Threshold** on intensity: given, or chosen from the whole log (:func:`choose_threshold`):
   when almost no beam carries any intensity (under ``SEGMENTED_FRACTION``) the log was
   thresholded upstream and every return counts; otherwise Kittler-Illingworth minimum-error
   thresholding on the log intensities of the returns, which, unlike Otsu, copes with a bright
   class of a few beams against a thousand of ordinary surfaces (Otsu only when the classes are
   too clean for it). The split counts only when its bright class is clearly brighter
   (``BRIGHT_RATIO``); without one, a log where most beams are empty is taken as thresholded
   upstream (many reflectors in view), any other has no reflectors.
2. **Clusters** of neighbouring beams above it (a gap of one beam is bridged; a range jump larger
   than the reflector's radius starts a new cluster); clusters wider than the cylinder could be
   are rejected.
3. **Centre** of a cylinder of known radius: least-squares circle fit with the radius fixed
   (Gauss-Newton on the centre), started behind the surface so it converges to the centre
   farther from the lidar. The detection's range is the distance to the centre, not the surface.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from reflectorcli.io.lidarlog import LaserFrame

__all__ = [
    "SEGMENTED_FRACTION",
    "BRIGHT_RATIO",
    "Detections",
    "ScanResult",
    "kittler_illingworth",
    "choose_threshold",
    "otsu",
    "fit_cylinder",
    "extract_reflectors",
    "scan_log",
]


#: A log in which fewer beams than this fraction carry any intensity was thresholded upstream.
SEGMENTED_FRACTION = 0.1
#: The bright class must be this many times brighter (median) than the rest to count as reflectors.
BRIGHT_RATIO = 3.0



@dataclass(frozen=True, eq=False)
class Detections:
    """Reflectors found in one frame: centre ``ranges`` (m), ``bearings`` (rad), beams per
    reflector (``hits``), peak intensity and nearest surface range."""

    ranges: NDArray[np.float64]
    bearings: NDArray[np.float64]
    hits: NDArray[np.int64]
    intensity: NDArray[np.float64]
    surface: NDArray[np.float64]
    #: clusters above the threshold that could not be a cylinder of the given radius
    rejected: int = 0

    def __len__(self) -> int:
        return len(self.ranges)


@dataclass(frozen=True, eq=False)
class ScanResult:
    """Every frame's detections and how they were found."""

    frames: tuple[LaserFrame, ...]
    detections: tuple[Detections, ...]
    threshold: float
    threshold_method: str
    radius: float
    warnings: tuple[str, ...] = field(default=())


def kittler_illingworth(values: NDArray[np.float64], bins: int = 256) -> float | None:
    """Minimum-error threshold (Kittler & Illingworth 1986) of a sample; None when it has no two classes."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if len(v) < 4 or v.max() <= v.min():
        return None
    h, e = np.histogram(v, bins=bins)
    c = (e[:-1] + e[1:]) / 2
    p = h / h.sum()
    P0 = np.cumsum(p)
    P1 = 1 - P0
    m0 = np.cumsum(p * c)
    s0 = np.cumsum(p * c * c)
    with np.errstate(all="ignore"):
        mu0, mu1 = m0 / P0, (m0[-1] - m0) / P1
        v0 = s0 / P0 - mu0**2
        v1 = (s0[-1] - s0) / P1 - mu1**2
        J = 1 + P0 * np.log(v0) + P1 * np.log(v1) - 2 * (P0 * np.log(P0) + P1 * np.log(P1))
    # a class narrower than one bin is a histogram artefact, not a Gaussian
    width2 = (e[1] - e[0]) ** 2
    ok = (P0 > 0) & (P1 > 1e-12) & (v0 > width2) & (v1 > width2)
    if not ok.any():
        return None
    J = np.where(ok, J, np.inf)
    return float(e[int(np.argmin(J)) + 1])


def choose_threshold(frames: Sequence[LaserFrame]) -> tuple[float, str]:
    """An intensity threshold for reflector beams, from the whole log: ``(threshold, method)``."""
    inten = np.concatenate([f.intensities for f in frames]) if frames else np.zeros(0)
    inten = inten[np.isfinite(inten)]
    if len(inten) == 0:
        return math.nan, "none (the log has no intensities)"
    returns = inten[inten > 0]
    if len(returns) == 0:
        return math.inf, "none (no beam has any intensity)"
    segmented = (float(returns.min()), "segmented log (background zeroed): every return")
    frac = len(returns) / len(inten)
    if frac < SEGMENTED_FRACTION:
        # almost every beam carries nothing: the log was thresholded upstream
        return segmented
    logs = np.log(returns)
    t = kittler_illingworth(logs)
    method = "minimum-error (Kittler-Illingworth) on log intensity"
    if t is None:  # classes narrower than a histogram bin (clean synthetic levels): Otsu copes
        t = otsu(logs)
        method = "Otsu on log intensity"
    if t is not None:
        lo, hi = logs[logs < t], logs[logs >= t]
        # a retro-reflector returns several times what a diffuse surface does; a split of one
        # broad class is not a reflector class
        if len(lo) and len(hi) and float(np.median(hi) - np.median(lo)) >= math.log(BRIGHT_RATIO):
            return float(math.exp(t)), method
    if frac < 0.5:
        # no bright class among the returns, and most beams carry nothing: thresholded upstream
        # in view of many reflectors
        return segmented
    return math.inf, f"none (no intensity class {BRIGHT_RATIO:g}x brighter than the rest)"


def otsu(values: NDArray[np.float64], bins: int = 256) -> float | None:
    """Otsu's threshold (maximum between-class variance); the middle of the best plateau."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if len(v) < 2 or v.max() <= v.min():
        return None
    h, e = np.histogram(v, bins=bins)
    c = (e[:-1] + e[1:]) / 2
    w0 = np.cumsum(h).astype(float)
    w1 = w0[-1] - w0
    m0 = np.cumsum(h * c)
    with np.errstate(all="ignore"):
        sb = np.nan_to_num((m0[-1] * w0 / w0[-1] - m0) ** 2 / (w0 * w1))
    best = np.flatnonzero(sb >= sb.max() * (1 - 1e-12))
    return float((e[best[0] + 1] + e[best[-1] + 1]) / 2)


def fit_cylinder(angles: NDArray[np.float64], ranges: NDArray[np.float64], radius: float,
                 iterations: int = 20) -> tuple[float, float]:
    """Centre ``(range, bearing)`` of a cylinder of known ``radius`` from surface points.

    Least squares on ``|p_i - c| - radius`` over the centre ``c`` (Gauss-Newton), started at the
    nearest surface range plus the radius along the mean bearing. One beam: its range plus the
    radius, on its bearing.

    Examples
    --------
    Three points on a 45 mm cylinder whose centre is 2 m straight ahead:

    >>> a = np.array([-0.01, 0.0, 0.01])
    >>> u = 2.0 * np.sin(a)                       # lateral offsets of the beams at the centre
    >>> r = 2.0 * np.cos(a) - np.sqrt(0.045**2 - u**2)
    >>> d, b = fit_cylinder(a, r, 0.045)
    >>> round(d, 9), abs(round(b, 9))
    (2.0, 0.0)
    """
    a = np.asarray(angles, float)
    r = np.asarray(ranges, float)
    if len(r) == 1:
        return float(r[0] + radius), float(a[0])
    x, y = r * np.cos(a), r * np.sin(a)
    b0 = math.atan2(float(np.sin(a).mean()), float(np.cos(a).mean()))
    d0 = float(r.min()) + radius
    c = np.array([d0 * math.cos(b0), d0 * math.sin(b0)])
    for _ in range(iterations):
        dx, dy = x - c[0], y - c[1]
        dist = np.maximum(np.hypot(dx, dy), 1e-12)
        res = dist - radius
        J = np.stack([-dx / dist, -dy / dist], 1)
        JTJ = J.T @ J
        if abs(np.linalg.det(JTJ)) < 1e-18:  # points on a line through c: keep the start
            break
        step = np.linalg.solve(JTJ, -J.T @ res)
        c = c + step
        if float(np.hypot(*step)) < 1e-9:
            break
    d = float(np.hypot(*c))
    if not math.isfinite(d) or d < float(r.min()):  # converged in front of the surface: refuse it
        d, bearing = float(np.median(r)) + radius, b0
    else:
        bearing = math.atan2(float(c[1]), float(c[0]))
    return d, bearing


def _clusters(above: NDArray[np.bool_], ranges: NDArray[np.float64], max_jump: float) -> Iterator[NDArray[np.int64]]:
    idx = np.flatnonzero(above)
    if len(idx) == 0:
        return
    # split where more than one beam is missing or the range jumps
    brk = (np.diff(idx) > 2) | (np.abs(np.diff(ranges[idx])) > max_jump)
    starts = np.r_[0, np.flatnonzero(brk) + 1]
    ends = np.r_[starts[1:], len(idx)]
    for s, e in zip(starts, ends):
        yield idx[s:e]


def extract_reflectors(frame: LaserFrame, *, radius: float, threshold: float) -> Detections:
    """Reflector centres in one frame (see the module docstring)."""
    r = frame.ranges
    inten = frame.intensities
    with np.errstate(invalid="ignore"):
        above = np.isfinite(r) & (inten >= threshold) & np.isfinite(inten)
    out_r, out_b, out_h, out_i, out_s = [], [], [], [], []
    rejected = 0
    step = float(np.median(np.abs(np.diff(frame.angles)))) if len(frame.angles) > 1 else 0.0
    for cl in _clusters(above, r, radius):
        rr, aa = r[cl], frame.angles[cl]
        span = float(aa.max() - aa.min())
        chord = float(rr.min()) * span
        # the cylinder shows at most its diameter, plus one beam's width of footprint at each edge
        if chord > 2.0 * radius + 2.0 * float(rr.max()) * step + 1e-9:
            rejected += 1
            continue
        d, b = fit_cylinder(aa, rr, radius)
        out_r.append(d)
        out_b.append(b)
        out_h.append(len(cl))
        out_i.append(float(np.max(inten[cl])))
        out_s.append(float(rr.min()))
    return Detections(np.array(out_r, float), np.array(out_b, float), np.array(out_h, np.int64),
                      np.array(out_i, float), np.array(out_s, float), rejected)


def scan_log(frames: Sequence[LaserFrame], *, radius: float, threshold: float | None = None,
             progress: Callable[[int, int], None] | None = None) -> ScanResult:
    """Extract reflectors from every frame; threshold chosen from the log when not given.
    ``progress(done, total)`` is called after each frame."""
    warnings: list[str] = []
    if threshold is None:
        thr, method = choose_threshold(frames)
        if not math.isfinite(thr):
            warnings.append(f"no intensity threshold could be chosen: {method}; give one with --threshold")
    else:
        thr, method = float(threshold), "given"
    if frames and all(np.isnan(f.intensities).all() for f in frames):
        warnings.append("the log has no intensities: reflectors cannot be told from other surfaces")
    found: list[Detections] = []
    for f in frames:
        found.append(extract_reflectors(f, radius=radius, threshold=thr) if math.isfinite(thr)
                     else Detections(*(np.zeros(0),) * 2, np.zeros(0, np.int64), *(np.zeros(0),) * 2))
        if progress is not None:
            progress(len(found), len(frames))
    dets = tuple(found)
    return ScanResult(tuple(frames), dets, thr, method, radius, tuple(warnings))
