"""Where reflectors go: the paper's placement rule.

- :mod:`.placement` corner spots of every node's cell -> :class:`~reflectorcli.model.layout.Layout`

The as-built comparison lives in :mod:`reflectorcli.asbuilt`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from reflectorcli._lazy import lazy_exports

if TYPE_CHECKING:
    from reflectorcli.planning.placement import generate_layout, load_reflector_source

__all__ = ["generate_layout", "load_reflector_source"]

# each submodule is imported on first use of one of its names (see reflectorcli._lazy)
__getattr__, __dir__ = lazy_exports(__name__, {
    "placement": ["generate_layout", "load_reflector_source"],
})
