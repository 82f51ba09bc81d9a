"""Build small maps in memory for tests (no YAML file needed)."""

from __future__ import annotations

from typing import Any

from reflectorcli.model.schema import MapFile
from reflectorcli.model.topology import Topology, build_topology
from reflectorcli.io.yamlio import Marked


def topo_from(data: dict[str, Any]) -> Topology:
    base: dict[str, Any] = {"name": "t", "grid": {"spacing_m": 1.0}}
    base.update(data)
    marked = Marked("<test>", base, {})
    return build_topology(MapFile.model_validate(base), marked)


def xy_set(layout) -> set[tuple[float, float]]:
    return {(round(x, 6) + 0.0, round(y, 6) + 0.0) for x, y in layout.xy.tolist()}
