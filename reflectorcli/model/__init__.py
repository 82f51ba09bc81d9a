"""The site as data: the map schema (pydantic, at the file boundary), its topology and reflector layouts.

- :mod:`.vocab`    every choice once (sides, drop reasons, start cases, schemes, kinds) as Literals
- :mod:`.schema`   pydantic models of map, mission and layout files; located validation errors;
  deprecated keys (:class:`~reflectorcli.model.schema.Deprecated`) warned with the way on
- :mod:`.topology` lattice, nodes, roads, obstacles, lidar parameters (:func:`load_map`)
- :mod:`.layout`   :class:`Layout` (reflectors as arrays) and layout files (:func:`load_layout`, :func:`write_layout`)
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from reflectorcli._lazy import lazy_exports

if TYPE_CHECKING:
    from reflectorcli.model.layout import Layout, load_layout, write_layout
    from reflectorcli.model.topology import LidarParams, Topology, load_map

__all__ = ["Layout", "LidarParams", "Topology", "load_layout", "load_map", "write_layout"]

# each submodule is imported on first use of one of its names (see reflectorcli._lazy)
__getattr__, __dir__ = lazy_exports(__name__, {
    "layout": ["Layout", "load_layout", "write_layout"],
    "topology": ["LidarParams", "Topology", "load_map"],
})
