"""The one sensing model: which reflectors a lidar sees, from a point and along a road.

``check``, the simulator and ``optimize`` all ask the same question, so they share this
module. A reflector ``j`` is **visible** from the lidar at ``L`` with heading ``psi`` when
all of these hold (issue 12; CONTRACT.md "Additions" has the map keys):

1. range: ``min_range <= d <= max_range`` (``d = |Q - L|``, ``Q`` the reflector's centre;
   a lidar inside a cylinder sees nothing of it);
2. field of view: the centre bearing is within ``fov / 2`` of ``psi`` (touching the edge counts);
3. full hit: ``d <= reflector_range`` and the apparent width is at least ``d * resolution``
   (a cylinder's diameter; a flat reflector's ``width * cos(incidence)``, seen only from its
   front with ``incidence <= max_incidence``);
4. line of sight: no obstacle crosses ``L -> Q`` (the caller's obstacle test, see :func:`visible`);
5. separated: no **nearer** reflector ``k`` (``d_k^2 <= d_j^2 + NEARER_TOL``: a tie hides both)
   comes within one beam footprint of it in angle. A cylinder of radius ``r`` spans
   ``bearing +- asin(r / d)``; a flat one spans its two end points. With
   ``beam(d) = beam_width + d * divergence`` and ``phi = beam(d_j) / d_j``, ``j`` is hidden by
   ``k`` when the angular gap between the two spans is at most ``phi`` (for cylinders
   ``|bearing_j - bearing_k| <= alpha_j + alpha_k + phi``); touching counts. Any reflector
   standing there hides, whether or not the lidar sees it itself (it is a solid object). A
   lidar inside a reflector sees nothing behind it either.

::

      L ----------- k ------------ j        alpha_k = asin(r_k / d_k)
        \\  ) alpha_k + alpha_j + phi        j hidden when the bearings differ by no more
         `-----------------------.          than the two half-widths plus the footprint angle

Along a straight road the lidar moves on a line ``L(t) = P0 + t u``; the set of ``t`` where
``j`` is visible is a union of intervals, found here **exactly**:

* rules 1-3 are closed form (an annulus, a half-line for the field of view, a cone and a
  quadratic for a flat reflector's incidence and full hit);
* rule 4 is the caller's shadow intervals (:func:`sight_shadows` reuses the obstacle
  shadows of :mod:`reflectorcli.coverage`);
* rule 5: ``k`` can hide ``j`` somewhere on a piece of ``j``'s stretch only when ``k`` lies
  within ``rho`` of the triangle (piece, ``Q_j``) (``rho`` bounds ``d_k * sin`` of the allowed
  angle), so candidate pairs come from a bucketed box query in the segment's frame. For two
  cylinders and no footprint the condition is algebraic: with ``v = Q - L``,
  ``|dtheta| <= alpha_j + alpha_k`` is ``v_j.v_k + r_j r_k >= 0`` and
  ``|r_k v_j + r_j v_k|^2 >= (v_j x v_k)^2``, and both sides are quadratic in ``t`` (Lagrange's
  identity), so the hidden set is solved in closed form. Otherwise (a footprint, a flat
  reflector) the line is cut at the pair's critical points (foot points, the collinear point,
  where the nearer one changes, the footprint-free roots), each piece is sampled on a grid
  refined towards its ends, and every change of the hidden state is bisected to
  :data:`T_TOL` metres, using the very arithmetic of the point rule.

The brute-force oracle (sample by sample along a road, :func:`visible` at every sample) is
:mod:`reflectorcli.geometry.visibility_brute`.

One idea per module; this one holds the rule's text and :func:`visible_stretches` (the three
parts along a line put together), and every name of the modules below is importable from here:

- :mod:`.shapes`     :class:`Reflectors` (cylinders, flat tape), :class:`LidarRule`, :func:`shapes_of`
- :mod:`.pointrule`  rules 1-5 from one pose: :func:`visible`, :func:`visibility_reasons`
- :mod:`.stretches`  rules 1-3 along a line in closed form; :func:`subtract_stretches`
- :mod:`.sweep`      the interval sweep (shared with ``check``'s coverage)
- :mod:`.occlusion`  rules 4 and 5 along a line: :func:`sight_shadows`, :func:`hidden_pieces`
- :mod:`.echoes`     what a scan returns at rule 5's edges: :func:`scan_echoes`
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from reflectorcli.geometry.angles import TWO_PI as _TWO_PI
from reflectorcli.geometry.angles import wrap_angles as _wrap
from reflectorcli.geometry.shapes import (  # noqa: F401
    Vec,
    CYLINDER,
    F,
    FLAT,
    LidarRule,
    REFLECTOR_TYPES,
    Reflectors,
    shapes_of,
    _dist_to_segment,
)
from reflectorcli.geometry.pointrule import (  # noqa: F401
    angular_spans,
    hidden_mask,
    NEARER_TOL,
    REASONS,
    SightArg,
    visibility_reasons,
    visible,
    _apparent_ok,
    _incidence_cos,
)
from reflectorcli.geometry.stretches import (  # noqa: F401
    candidate_stretches,
    Stretches,
    subtract_stretches,
    T_TOL,
    _frame,
    _half_line_ge0,
    _quad_ge0,
)
from reflectorcli.geometry.occlusion import (  # noqa: F401
    hidden_pieces,
    occlude,
    sight_shadows,
    _band_query,
    _ends,
    _FRACS,
    _hidden_closed,
    _hidden_closed_near,
    _hidden_numeric,
    _hidden_raw,
    _hidden_state,
    _hider_pairs,
    _quad_roots,
    _rho,
)
from reflectorcli.geometry.echoes import (  # noqa: F401
    cylinder_echoes,
    Echoes,
    pairs_near,
    resolve_echoes,
    scan_echoes,
    _echoes_general,
    _largest_free,
)
from reflectorcli.geometry.sweep import sort_by_key as _sort_by_key  # noqa: F401

__all__ = [
    "CYLINDER",
    "FLAT",
    "REFLECTOR_TYPES",
    "NEARER_TOL",
    "T_TOL",
    "REASONS",
    "Reflectors",
    "LidarRule",
    "angular_spans",
    "hidden_mask",
    "visible",
    "visibility_reasons",
    "Stretches",
    "candidate_stretches",
    "hidden_pieces",
    "subtract_stretches",
    "visible_stretches",
    "occlude",
    "Echoes",
    "scan_echoes",
    "cylinder_echoes",
    "resolve_echoes",
    "pairs_near",
    "shapes_of",
    "sight_shadows",
]


def visible_stretches(p0: Vec, u: Vec, length: float, refl: Reflectors, rule: LidarRule, *,
                      heading: int | None = None, shadows: Stretches | None = None, obstacles: Sequence[Any] = (),
                      idx: Any = None) -> Stretches:
    """Where each reflector is visible from the lidar at ``P0 + t u``, ``t`` in ``[0, length]``.

    ``heading`` (+1 / -1: the lidar faces ``+u`` / ``-u``; ``None``: ignore the field of view).
    Line of sight: ``shadows`` (open blocked intervals per reflector) or ``obstacles`` (shapely
    polygons, through :func:`sight_shadows`). ``idx`` restricts the targets (all reflectors
    still hide). Returns sorted, disjoint stretches per reflector.

    >>> poles = Reflectors.cylinders([[x, 0.5] for x in range(0, 30)])
    >>> s = visible_stretches((0, 0), (1, 0), 20.0, poles, LidarRule(), heading=1, idx=[20])
    >>> [(round(a, 3), round(b, 3)) for a, b in s.of(20)]
    [(13.27, 20.0)]
    """
    ua = np.asarray(u, dtype=float)
    u = ua / float(np.hypot(ua[0], ua[1]))
    cand = candidate_stretches(p0, u, 0.0, float(length), refl, rule, heading, idx)
    if shadows is None and len(obstacles):
        shadows = sight_shadows(p0, u, refl, cand, obstacles)
    if shadows is not None and len(shadows):
        cand = subtract_stretches(cand, shadows)
    hid = hidden_pieces(p0, u, refl, rule, cand)
    return subtract_stretches(cand, hid)
