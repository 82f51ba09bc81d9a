"""One joint least-squares problem over the laser poses, the reflector positions and the lidar's
range offset.

Unknowns: the laser's pose at every used scan, the position of every landmark (planned
reflectors seen, unexpected ones found) and one range offset of the detections. Residuals, each
in units of its standard deviation:

- every detection: range (plus the offset) and bearing from the pose to the landmark against the
  measured ones;
- every odometry increment between consecutive scans against the poses' relative pose;
- a loose prior (``PRIOR_STD``, 10 m) of every planned landmark at its plan spot: it only keeps
  the problem from drifting as a whole (rows of two columns each keep the Jacobian sparse), and
  one of the offset at zero (``OFFSET_STD``);
- the gauge is then fixed by the plan as a whole: the rigid motion that best puts the planned
  landmarks on their plan spots (least squares over all of them; a few moved reflectors hardly
  move it) is applied to the solution, and the covariance is taken with the same three
  conditions (zero mean shift, zero mean rotation about the centroid) as hard constraints.

The range offset: a centre fitted with the radius fixed to beams with range noise lies nearer
than the true centre (by about ``sigma^2 / 2R``: 1.4-2.3 mm for 10 mm of noise on a 40 mm
cylinder, the more the fewer beams), and a real lidar has an offset of its own. Left out, each
reflector moves by it towards the drive's path (most are seen from one side only).

Gauss-Newton on the analytic sparse Jacobian (a sparse direct solve per step) with a robust loss
as iteratively reweighted least squares (Huber: edge returns and a few wrong associations do not
pull), run to convergence. Detections are weighted by class of beams on the reflector: after a
first solution every class's range and bearing spread is estimated from its residuals (variance
components) and the problem is solved again with them; a centre fitted to two beams is much worse
across the beam than the lidar's stated noise, one fitted to twenty is better along it.

The covariance of the landmarks comes from the information ``J^T W J`` at the solution, plus the
gauge's own uncertainty: the plan fixes the frame only as well as the plan spots agree with where
the reflectors stand, so the installation scatter (estimated robustly from the solution against
the plan) over the number of planned landmarks is added as a shift and a rotation common to all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .associate import relative

__all__ = ["Adjusted", "adjust"]

#: deviation of the gauge conditions in the covariance (m; rad): hard constraints in practice
GAUGE_STD = 1e-5
#: the loose prior of a planned landmark at its plan spot (m)
PRIOR_STD = 10.0
#: the prior of the range offset at zero (m)
OFFSET_STD = 0.05
#: detections are weighted by class of beams on the reflector: 2, 3, 4-5, 6-9, 10 and more
HIT_CLASSES = (3, 4, 6, 10)
#: a class's spread is estimated from this many detections or more, else from all of them
MIN_CLASS = 30
#: Gauss-Newton steps at most per solution, and the step (m, rad) that counts as converged
MAX_STEPS = 30
STEP_TOL = 3e-5


@dataclass(frozen=True, eq=False)
class Adjusted:
    poses: NDArray[np.float64]
    landmarks: NDArray[np.float64]
    #: per landmark: the 2 x 2 covariance
    cov: NDArray[np.float64]
    rms_range_m: float
    rms_bearing_rad: float
    iterations: int
    status: str
    #: the range offset estimated (m, added to the model's range)
    range_offset_m: float = 0.0
    #: the installation scatter of the planned landmarks against the plan (m, robust)
    scatter_m: float = 0.0


def _wrap(a: NDArray[np.float64]) -> NDArray[np.float64]:
    return (a + math.pi) % (2 * math.pi) - math.pi


def adjust(poses0: NDArray[np.float64], odom: NDArray[np.float64], lm0: NDArray[np.float64],
           planned: NDArray[np.bool_], plan_xy: NDArray[np.float64], scan: NDArray[np.int64],
           landmark: NDArray[np.int64], ranges: NDArray[np.float64], bearings: NDArray[np.float64], *,
           range_std: float, bearing_std: float, odom_trans_std: float = 0.01, odom_rot_std: float = 0.005,
           odom_rel: float = 0.02, loss_scale: float = 1.5, hits: NDArray[np.int64] | None = None,
           reweight: bool = True, offset: bool = True) -> Adjusted:
    """Solve (see the module docstring). ``planned[j]``: landmark ``j`` is planned (its plan spot
    is ``plan_xy[j]``; only planned ones fix the gauge). ``hits``: beams per detection (its
    weighting class, :func:`noise_classes`; none: one class); ``reweight``: solve again with the
    classes' spreads; ``offset``: estimate the range offset (else it stays zero)."""
    P, L = len(poses0), len(lm0)
    n_obs = len(scan)
    scan = np.asarray(scan, dtype=np.int64)
    landmark = np.asarray(landmark, dtype=np.int64)
    dodo = relative(odom[:-1], odom[1:]) if P > 1 else np.zeros((0, 3))
    dist = np.hypot(dodo[:, 0], dodo[:, 1])
    s_t = odom_trans_std + odom_rel * dist
    s_h = odom_rot_std + odom_rel * dist
    pl = np.flatnonzero(planned)
    c = plan_xy[pl].mean(axis=0)
    arm = plan_xy[pl] - c
    arm2 = float(np.sum(arm * arm)) or 1.0
    sr0, sb0 = max(range_std, 1e-4), max(bearing_std, 1e-5)
    sr, sb = np.full(n_obs, sr0), np.full(n_obs, sb0)
    cls = noise_classes(hits if hits is not None else np.full(n_obs, 2, dtype=np.int64))
    K = 1  # one offset: one per class is confounded with the range itself (fewer beams, farther)
    n_x = 3 * P + 2 * L + K
    i_off = 3 * P + 2 * L
    o_col = np.full(n_obs, i_off)
    n_odo = max(P - 1, 0)
    # row layout: detections (range, bearing interleaved), odometry (x, y, heading), priors, offset
    base = 2 * n_obs
    g0 = base + 3 * n_odo
    m = g0 + 2 * len(pl) + K

    def residuals(x: NDArray[np.float64]) -> NDArray[np.float64]:
        p = x[: 3 * P].reshape(P, 3)
        q = x[3 * P: 3 * P + 2 * L].reshape(L, 2)
        d = q[landmark] - p[scan, :2]
        pr = np.hypot(d[:, 0], d[:, 1])
        pb = _wrap(np.arctan2(d[:, 1], d[:, 0]) - p[scan, 2])
        out = np.empty(m)
        out[0:base:2] = (pr + x[o_col] - ranges) / sr
        out[1:base:2] = _wrap(pb - bearings) / sb
        if P > 1:
            rel = relative(p[:-1], p[1:]) - dodo
            rel[:, 2] = _wrap(rel[:, 2])
            out[base:g0] = np.column_stack([rel[:, 0] / s_t, rel[:, 1] / s_t, rel[:, 2] / s_h]).ravel()
        out[g0:m - K] = ((q[pl] - plan_xy[pl]) / PRIOR_STD).ravel()
        out[m - K:] = x[i_off:] / OFFSET_STD
        return out

    def jacobian(x: NDArray[np.float64]) -> Any:
        from scipy.sparse import csr_matrix

        p = x[: 3 * P].reshape(P, 3)
        q = x[3 * P: 3 * P + 2 * L].reshape(L, 2)
        d = q[landmark] - p[scan, :2]
        r2 = np.maximum(d[:, 0] ** 2 + d[:, 1] ** 2, 1e-18)
        r = np.sqrt(r2)
        ux, uy = d[:, 0] / r, d[:, 1] / r
        rows, cols, vals = [], [], []
        ir = 2 * np.arange(n_obs)
        cp, cq = 3 * scan, 3 * P + 2 * landmark
        # range: d|q - p| = u . (dq - dp); plus the offset
        for col, v in ((cp, -ux), (cp + 1, -uy), (cq, ux), (cq + 1, uy), (o_col, np.ones(n_obs))):
            rows.append(ir)
            cols.append(col)
            vals.append(v / sr)
        # bearing: atan2(dy, dx) - heading
        bx, by = -d[:, 1] / r2, d[:, 0] / r2
        for col, v in ((cp, -bx), (cp + 1, -by), (cp + 2, -np.ones(n_obs)), (cq, bx), (cq + 1, by)):
            rows.append(ir + 1)
            cols.append(col)
            vals.append(v / sb)
        if P > 1:
            a, b = p[:-1], p[1:]
            ca, sa = np.cos(a[:, 2]), np.sin(a[:, 2])
            dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
            rx, ry = ca * dx + sa * dy, -sa * dx + ca * dy
            k = np.arange(n_odo)
            ca_ = 3 * k
            cb_ = 3 * k + 3
            ox = base + 3 * k
            for row, col, v in ((ox, ca_, -ca), (ox, ca_ + 1, -sa), (ox, ca_ + 2, ry), (ox, cb_, ca), (ox, cb_ + 1, sa),
                                (ox + 1, ca_, sa), (ox + 1, ca_ + 1, -ca), (ox + 1, ca_ + 2, -rx), (ox + 1, cb_, -sa),
                                (ox + 1, cb_ + 1, ca)):
                rows.append(row)
                cols.append(col)
                vals.append(v / s_t)
            for row, col, v in ((ox + 2, ca_ + 2, -np.ones(n_odo)), (ox + 2, cb_ + 2, np.ones(n_odo))):
                rows.append(row)
                cols.append(col)
                vals.append(v / s_h)
        kp = np.arange(len(pl))
        for j in (0, 1):
            rows.append(g0 + 2 * kp + j)
            cols.append(3 * P + 2 * pl + j)
            vals.append(np.full(len(pl), 1.0 / PRIOR_STD))
        rows.append(m - K + np.arange(K))
        cols.append(i_off + np.arange(K))
        vals.append(np.full(K, 1.0 / OFFSET_STD if offset else 1.0 / GAUGE_STD))
        return csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(m, n_x))

    def huber(res: NDArray[np.float64]) -> NDArray[np.float64]:
        a = np.abs(res)
        return np.where(a <= loss_scale, 1.0, loss_scale / np.maximum(a, 1e-300))

    def solve(x: NDArray[np.float64]) -> tuple[NDArray[np.float64], Any, NDArray[np.float64], int, bool]:
        for it in range(1, MAX_STEPS + 1):
            res = residuals(x)
            J = jacobian(x)
            w = huber(res)
            JW = J.T @ _diag(w)
            step = _factor(JW @ J).solve(-(JW @ res))
            x = x + step
            if not offset:
                x[i_off:] = 0.0
            if float(np.max(np.abs(step))) < STEP_TOL:
                return x, J, w, it, True
        return x, J, w, MAX_STEPS, False

    x0 = np.concatenate([poses0.ravel(), lm0.ravel(), np.zeros(K)])
    x, J, w, steps, converged = solve(x0)
    if reweight and n_obs:
        r0 = residuals(x)[:base]
        sr = sr * class_spread(r0[0::2], cls)[cls]
        sb = sb * class_spread(r0[1::2], cls)[cls]
        x, J, w, more, converged = solve(x)
        steps += more
    # ---- the gauge: the rigid motion putting the planned landmarks best on the plan
    q = x[3 * P: 3 * P + 2 * L].reshape(L, 2)
    qc = q[pl].mean(axis=0)
    A, B = q[pl] - qc, plan_xy[pl] - c
    rot = math.atan2(float(np.sum(A[:, 0] * B[:, 1] - A[:, 1] * B[:, 0])), float(np.sum(A * B)))
    cr, sr_ = math.cos(rot), math.sin(rot)
    R = np.array([[cr, -sr_], [sr_, cr]])
    q_new = (q - qc) @ R.T + c
    p = x[: 3 * P].reshape(P, 3).copy()
    p[:, :2] = (p[:, :2] - qc) @ R.T + c
    p[:, 2] += rot
    x = np.concatenate([p.ravel(), q_new.ravel(), x[i_off:]])
    ro = residuals(x)[:base]
    # landmark covariance from the information matrix, the gauge conditions as hard constraints:
    # C - C G^T (G C G^T)^-1 G C on the landmarks' block C of its inverse (G: the three conditions)
    JW = J.T @ _diag(w)
    nl = 2 * L
    npl = len(pl)
    G = np.zeros((3, nl))
    G[0, 2 * pl] = 1.0 / npl
    G[1, 2 * pl + 1] = 1.0 / npl
    G[2, 2 * pl] = -arm[:, 1] / arm2
    G[2, 2 * pl + 1] = arm[:, 0] / arm2
    try:
        C = _Normal(JW @ J, 3 * P).inverse_rest()[:nl, :nl]
        C = 0.5 * (C + C.T)
        CG = C @ G.T
        cov_l = C - CG @ np.linalg.solve(G @ CG, CG.T)
    except (RuntimeError, ValueError, np.linalg.LinAlgError):
        cov_l = np.full((nl, nl), np.nan)
    # scale by the observations' own spread when it exceeds the stated noise (a robust estimate)
    mad = np.median(np.abs(ro)) / 0.6745 if len(ro) else 1.0
    cov_l = cov_l * max(1.0, float(mad) ** 2)
    cov = np.stack([cov_l[2 * j: 2 * j + 2, 2 * j: 2 * j + 2] for j in range(L)]) if L else np.zeros((0, 2, 2))
    # the gauge's own uncertainty: the plan spots scatter about the reflectors by the installation
    dev = q_new[pl] - plan_xy[pl]
    # per axis, from the median distance (a Rayleigh's median is sigma sqrt(2 ln 2)): moved ones hardly count
    scatter = float(np.median(np.hypot(dev[:, 0], dev[:, 1]))) / math.sqrt(2 * math.log(2)) if npl else 0.0
    if L and npl:
        v_shift = scatter**2 / npl
        v_rot = scatter**2 / arm2
        lever = q_new - c
        perp = np.column_stack([-lever[:, 1], lever[:, 0]])
        cov = cov + v_shift * np.eye(2)[None] + v_rot * perp[:, :, None] * perp[:, None, :]
    return Adjusted(poses=x[: 3 * P].reshape(P, 3), landmarks=x[3 * P: 3 * P + nl].reshape(L, 2), cov=cov,
                    rms_range_m=float(np.sqrt(np.mean((ro[0::2] * sr) ** 2))) if n_obs else math.nan,
                    rms_bearing_rad=float(np.sqrt(np.mean((ro[1::2] * sb) ** 2))) if n_obs else math.nan,
                    iterations=steps, status="converged" if converged else f"stopped after {MAX_STEPS} steps",
                    range_offset_m=float(x[i_off]), scatter_m=scatter)


def _diag(w: NDArray[np.float64]) -> Any:
    from scipy.sparse import diags

    return diags(w)


def _factor(H: Any) -> Any:
    """Sparse LU of the normal matrix, in an order for symmetric matrices (minimum degree on
    ``A^T + A``: a third of the fill of the default order here)."""
    from scipy.sparse.linalg import splu

    return splu(H.tocsc(), permc_spec="MMD_AT_PLUS_A")


class _Normal:
    """The normal matrix ``H`` split into the poses (the first ``n_p`` unknowns: banded, each pose
    touches its neighbours only) and the rest (landmarks, offset): ``S^-1``, the inverse of the
    Schur complement ``S = D - B^T A^-1 B`` (a few hundred unknowns), is the rest's block of
    ``H^-1``, the landmarks' covariance, without inverting ``H`` (thousands of poses)."""

    def __init__(self, H: Any, n_p: int) -> None:
        from scipy.linalg import cho_factor
        from scipy.sparse.linalg import splu

        H = H.tocsc()
        self.n_p = n_p
        self.A = splu(H[:n_p, :n_p], permc_spec="MMD_AT_PLUS_A")
        self.B = H[:n_p, n_p:].toarray()
        self.AiB = self.A.solve(self.B) if n_p else self.B
        S = H[n_p:, n_p:].toarray() - self.B.T @ self.AiB
        self.S = 0.5 * (S + S.T)
        self.cho = cho_factor(self.S)

    def inverse_rest(self) -> NDArray[np.float64]:
        from scipy.linalg import cho_solve

        return np.asarray(cho_solve(self.cho, np.eye(len(self.S))))


def noise_classes(hits: NDArray[np.int64]) -> NDArray[np.int64]:
    """The weighting class of every detection by its beams (:data:`HIT_CLASSES`).

    >>> noise_classes(np.array([2, 3, 4, 5, 6, 9, 10, 40])).tolist()
    [0, 1, 2, 2, 3, 3, 4, 4]
    """
    return np.searchsorted(np.asarray(HIT_CLASSES), np.asarray(hits), side="right").astype(np.int64)


def class_spread(res: NDArray[np.float64], cls: NDArray[np.int64], n_classes: int = len(HIT_CLASSES) + 1
                 ) -> NDArray[np.float64]:
    """Per class, the robust spread (1.4826 x the median absolute residual) of residuals already
    divided by their stated deviation: the factor the stated deviation is off by. A class with
    fewer than :data:`MIN_CLASS` residuals gets the spread of all of them.

    >>> rng = np.random.default_rng(0)
    >>> r = np.concatenate([rng.normal(0, 1, 2000), rng.normal(0, 3, 2000)])
    >>> [round(float(v), 1) for v in class_spread(r, np.repeat([0, 1], 2000), 3)]
    [1.0, 3.0, 1.6]
    """
    res = np.abs(np.asarray(res, dtype=float))
    pooled = 1.4826 * float(np.median(res)) if len(res) else 1.0
    out = np.full(n_classes, pooled if pooled > 0 else 1.0)
    for k in range(n_classes):
        r = res[cls == k]
        if len(r) >= MIN_CLASS and float(np.median(r)) > 0:
            out[k] = 1.4826 * float(np.median(r))
    return out
