"""The site handed to other tools: the road graph in a fleet manager's format, and back.

- :mod:`~reflectorcli.interchange.graph`: the stop-and-turn graph of a map (:class:`SiteGraph`)
  with each node's position tolerance from ``check`` and the map id and version;
- :mod:`~reflectorcli.interchange.lif`: VDMA LIF 1.0.0 JSON (write and read);
- :mod:`~reflectorcli.interchange.opentcs`: openTCS plant model 7.0.0 XML (write and read);
- :mod:`~reflectorcli.interchange.nav2`: nav2 route graph GeoJSON (write);
- :mod:`~reflectorcli.interchange.graph_import`: a foreign graph back into a map file.

None of these formats carries reflectors: the reflector map (the layout file, the imk sheet)
goes beside the graph under the same map id and version.
"""

from __future__ import annotations

__all__ = ["EXPORT_FORMATS"]

#: The formats ``export`` writes, and the suffix of each.
EXPORT_FORMATS = {"lif": ".lif.json", "opentcs": ".xml", "nav2": ".geojson"}
