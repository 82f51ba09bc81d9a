"""The as-built layout: the plan with the positions found on site, from a survey or a drive.

One rule for both (``survey --check -o`` and ``map-reflectors -o``):

- a planned reflector found on site keeps its id, road, node and side, at its found position;
- a missing one is removed; one found where the plan has none is added with side ``surveyed``
  and no road or node;
- a calibration node of the plan stays one only when every corner spot of every road through
  it still holds its reflector within tolerance: a node is calibrated by standing centred
  between those reflectors, so a missing or displaced corner biases it. A node that loses its
  calibration loses its start roles; a charger or station that does is warned about.
"""

from __future__ import annotations

import os
from collections.abc import Collection, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from reflectorcli.asbuilt.compare import AsBuiltCheck
from reflectorcli.model.layout import MERGE_TOL, Layout, write_layout
from reflectorcli.model.topology import Topology
from reflectorcli.model.vocab import Side
from reflectorcli.planning.placement import corner_spots

__all__ = ["kept_calibration_nodes", "build_as_built", "as_built_layout", "write_as_built_layout"]

SURVEYED: Side = "surveyed"


def kept_calibration_nodes(topo: Topology, plan: Layout, bad: Collection[str]) -> tuple[str, ...]:
    """The plan's calibration nodes whose every corner spot still holds a reflector not in
    ``bad`` (the ids missing or out of tolerance), in plan order."""
    if not plan.calibration_nodes or not len(plan):
        return ()
    spot_xy, _, spot_node, _ = corner_spots(topo)  # the placement rule's corner spots, one source of truth
    dist, k = plan.tree.query(spot_xy, distance_upper_bound=MERGE_TOL)
    k = np.asarray(k, dtype=np.int64)
    good = np.ones(len(plan), dtype=bool)
    for rid in bad:
        j = plan.index.get(rid)
        if j is not None:
            good[j] = False
    held = np.isfinite(dist)
    spot_ok = np.zeros(len(spot_xy), dtype=bool)
    spot_ok[held] = good[k[held]]
    node_ok = np.ones(len(topo.nodes), dtype=bool)
    np.logical_and.at(node_ok, spot_node, spot_ok)
    out = []
    for nid in plan.calibration_nodes:
        ni = topo.node_index.get(nid)
        if ni is not None and node_ok[ni]:
            out.append(nid)
    return tuple(out)


def build_as_built(topo: Topology, plan: Layout, found: Mapping[str, tuple[float, float]],
                   unexpected: Sequence[tuple[str, float, float]], out_of_tolerance: Collection[str]) -> Layout:
    """The as-built layout (module notes): ``found`` maps planned ids to their position on site
    (a planned id not in it is missing), ``unexpected`` lists ``(id, x, y)`` found off the plan,
    ``out_of_tolerance`` the found ids beyond the tolerance."""
    ids: list[str] = []
    xy: list[tuple[float, float]] = []
    road: list[str | None] = []
    node: list[str | None] = []
    side: list[Side] = []
    for k, rid in enumerate(plan.ids):
        at = found.get(rid)
        if at is None:
            continue
        ids.append(rid)
        xy.append((float(at[0]), float(at[1])))
        road.append(plan.road[k])
        node.append(plan.node[k])
        side.append(plan.side[k])
    for uid, ux, uy in unexpected:
        ids.append(uid)
        xy.append((float(ux), float(uy)))
        road.append(None)
        node.append(None)
        side.append(SURVEYED)
    bad = {rid for rid in plan.ids if rid not in found} | set(out_of_tolerance)
    calib = kept_calibration_nodes(topo, plan, bad)
    kept = set(calib)
    warnings = list(plan.warnings)
    for nid in plan.calibration_nodes:
        if nid in kept:
            continue
        ni = topo.node_index.get(nid)
        tags = set(topo.nodes[ni].tags) & {"charger", "station"} if ni is not None else set()
        if tags:
            warnings.append(f"{', '.join(sorted(tags))} node '{nid}' is no longer a calibration node as built: "
                            "a corner reflector is missing or out of tolerance")
    points: NDArray[np.float64] = np.array(xy, dtype=float).reshape(-1, 2)
    return Layout(
        map_name=plan.map_name,
        diameter=plan.diameter,
        height=plan.height,
        ids=tuple(ids),
        xy=points,
        road=tuple(road),
        node=tuple(node),
        side=tuple(side),
        calibration_nodes=calib,
        start_roles=tuple((n, r) for n, r in plan.start_roles if n in kept),
        dropped=plan.dropped,
        warnings=tuple(warnings),
        map_path=plan.map_path if plan.map_path is not None else topo.source,
    )


def as_built_layout(topo: Topology, check: AsBuiltCheck) -> Layout:
    """The layout as built from a survey sheet's check (``survey --check``)."""
    return build_as_built(topo, check.plan, {d.id: (d.x, d.y) for d in check.deviations},
                          [(u.id, u.x, u.y) for u in check.unexpected], {d.id for d in check.out_of_tolerance})


def write_as_built_layout(topo: Topology, check: AsBuiltCheck, path: str | os.PathLike[str]) -> Layout:
    """Write :func:`as_built_layout` atomically with the layout writer; returns the layout."""
    lay = as_built_layout(topo, check)
    write_layout(lay, path, origin="as built, from `reflectorcli survey --check` (measured positions); "
                                   "re-run `reflectorcli check --layout` on it")
    return lay
