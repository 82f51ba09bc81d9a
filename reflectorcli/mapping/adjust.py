"""One joint least-squares problem over the laser poses and the reflector positions.

Unknowns: the laser's pose at every used scan and the position of every landmark (planned
reflectors seen, unexpected ones found). Residuals, each in units of its standard deviation:

- every detection: range and bearing from the pose to the landmark against the measured ones;
- every odometry increment between consecutive scans against the poses' relative pose;
- a loose prior (``PRIOR_STD``, 10 m) of every planned landmark at its plan spot: it only keeps
  the problem from drifting as a whole (rows of two columns each keep the Jacobian sparse);
- the gauge is then fixed by the plan as a whole: the rigid motion that best puts the planned
  landmarks on their plan spots (least squares over all of them; a few moved reflectors hardly
  move it) is applied to the solution, and the covariance is taken with the same three
  conditions (zero mean shift, zero mean rotation about the centroid) as hard constraints.

``scipy.optimize.least_squares`` (trust-region reflective) with the Jacobian's sparsity pattern
(finite differences by column groups) and a robust loss (Huber: edge returns and a few wrong
associations do not pull). The covariance of the landmarks comes from the Gauss-Newton
information ``JᵀJ`` at the solution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix

from .associate import relative

__all__ = ["Adjusted", "adjust"]

#: deviation of the gauge conditions in the covariance (m; rad): hard constraints in practice
GAUGE_STD = 1e-5
#: the loose prior of a planned landmark at its plan spot (m)
PRIOR_STD = 10.0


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


def _wrap(a: NDArray[np.float64]) -> NDArray[np.float64]:
    return (a + math.pi) % (2 * math.pi) - math.pi


def adjust(poses0: NDArray[np.float64], odom: NDArray[np.float64], lm0: NDArray[np.float64],
           planned: NDArray[np.bool_], plan_xy: NDArray[np.float64], scan: NDArray[np.int64],
           landmark: NDArray[np.int64], ranges: NDArray[np.float64], bearings: NDArray[np.float64], *,
           range_std: float, bearing_std: float, odom_trans_std: float = 0.01, odom_rot_std: float = 0.005,
           odom_rel: float = 0.02, loss_scale: float = 1.5) -> Adjusted:
    """Solve (see the module docstring). ``planned[j]``: landmark ``j`` is planned (its plan spot
    is ``plan_xy[j]``; only planned ones fix the gauge)."""
    P, L = len(poses0), len(lm0)
    n_obs = len(scan)
    dodo = relative(odom[:-1], odom[1:]) if P > 1 else np.zeros((0, 3))
    dist = np.hypot(dodo[:, 0], dodo[:, 1])
    s_t = odom_trans_std + odom_rel * dist
    s_h = odom_rot_std + odom_rel * dist
    pl = np.flatnonzero(planned)
    c = plan_xy[pl].mean(axis=0)
    arm = plan_xy[pl] - c
    arm2 = float(np.sum(arm * arm)) or 1.0
    sr, sb = max(range_std, 1e-4), max(bearing_std, 1e-5)

    def fun(x: NDArray[np.float64]) -> NDArray[np.float64]:
        p = x[: 3 * P].reshape(P, 3)
        q = x[3 * P:].reshape(L, 2)
        d = q[landmark] - p[scan, :2]
        pr = np.hypot(d[:, 0], d[:, 1])
        pb = _wrap(np.arctan2(d[:, 1], d[:, 0]) - p[scan, 2])
        res_obs = np.empty(2 * n_obs)
        res_obs[0::2] = (pr - ranges) / sr
        res_obs[1::2] = _wrap(pb - bearings) / sb
        rel = relative(p[:-1], p[1:]) - dodo if P > 1 else np.zeros((0, 3))
        rel[:, 2] = _wrap(rel[:, 2])
        res_odo = np.column_stack([rel[:, 0] / s_t, rel[:, 1] / s_t, rel[:, 2] / s_h]).ravel()
        prior = ((q[pl] - plan_xy[pl]) / PRIOR_STD).ravel()
        return np.concatenate([res_obs, res_odo, prior])

    m = 2 * n_obs + 3 * max(P - 1, 0) + 2 * len(pl)
    S = lil_matrix((m, 3 * P + 2 * L), dtype=np.int8)
    rows = np.arange(n_obs)
    for r0 in (0, 1):
        for k in range(3):
            S[2 * rows + r0, 3 * scan + k] = 1
        for k in range(2):
            S[2 * rows + r0, 3 * P + 2 * landmark + k] = 1
    base = 2 * n_obs
    for i in range(P - 1):
        for r0 in range(3):
            S[base + 3 * i + r0, 3 * i: 3 * i + 6] = 1
    g0 = base + 3 * max(P - 1, 0)
    S[g0 + 2 * np.arange(len(pl)), 3 * P + 2 * pl] = 1
    S[g0 + 2 * np.arange(len(pl)) + 1, 3 * P + 2 * pl + 1] = 1
    x0 = np.concatenate([poses0.ravel(), lm0.ravel()])
    sol = least_squares(fun, x0, jac_sparsity=S.tocsr(), method="trf", loss="huber", f_scale=loss_scale,
                        x_scale="jac", tr_solver="lsmr", max_nfev=25, xtol=1e-10, ftol=1e-10)
    x = sol.x.copy()
    # ---- the gauge: the rigid motion putting the planned landmarks best on the plan
    q = x[3 * P:].reshape(L, 2)
    qc = q[pl].mean(axis=0)
    A, B = q[pl] - qc, plan_xy[pl] - c
    rot = math.atan2(float(np.sum(A[:, 0] * B[:, 1] - A[:, 1] * B[:, 0])), float(np.sum(A * B)))
    cr, sr_ = math.cos(rot), math.sin(rot)
    R = np.array([[cr, -sr_], [sr_, cr]])
    q_new = (q - qc) @ R.T + c
    p = x[: 3 * P].reshape(P, 3).copy()
    p[:, :2] = (p[:, :2] - qc) @ R.T + c
    p[:, 2] += rot
    x = np.concatenate([p.ravel(), q_new.ravel()])
    res = fun(x)
    ro = res[: 2 * n_obs]
    # landmark covariance from the information matrix with the gauge conditions as hard rows
    J: Any = sol.jac  # sparse or dense, by the solver's choice
    H: NDArray[np.float64] = np.asarray((J.T @ J).toarray() if hasattr(J, "toarray") else J.T @ J)
    G = np.zeros((3, 3 * P + 2 * L))
    npl = len(pl)
    G[0, 3 * P + 2 * pl] = 1.0 / npl
    G[1, 3 * P + 2 * pl + 1] = 1.0 / npl
    G[2, 3 * P + 2 * pl] = -arm[:, 1] / arm2
    G[2, 3 * P + 2 * pl + 1] = arm[:, 0] / arm2
    H += G.T @ G / GAUGE_STD**2
    H[np.diag_indices_from(H)] += 1e-12
    nl = 2 * L
    try:
        Hi = np.linalg.inv(H)
        cov_l = Hi[3 * P:, 3 * P:]
    except np.linalg.LinAlgError:
        cov_l = np.full((nl, nl), np.nan)
    # scale by the observations' own spread when it exceeds the stated noise (a robust estimate)
    mad = np.median(np.abs(ro)) / 0.6745 if len(ro) else 1.0
    cov_l = cov_l * max(1.0, float(mad) ** 2)
    cov = np.stack([cov_l[2 * j: 2 * j + 2, 2 * j: 2 * j + 2] for j in range(L)]) if L else np.zeros((0, 2, 2))
    return Adjusted(poses=x[: 3 * P].reshape(P, 3), landmarks=x[3 * P:].reshape(L, 2), cov=cov,
                    rms_range_m=float(np.sqrt(np.mean((ro[0::2] * sr) ** 2))) if n_obs else math.nan,
                    rms_bearing_rad=float(np.sqrt(np.mean((ro[1::2] * sb) ** 2))) if n_obs else math.nan,
                    iterations=int(sol.nfev), status=str(sol.message))
