"""As built against plan: one comparison and one as-built layout, fed by a survey or by a drive.

- :mod:`.compare` measured positions against the plan by id (:func:`compare_as_built`, the
  ``survey --check`` result) and the one tolerance judgement (:func:`within_tolerance`)
- :mod:`.layout`  the as-built layout and its calibration-node rule (:func:`build_as_built`),
  for ``survey --check -o`` and ``map-reflectors -o`` alike
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from reflectorcli._lazy import lazy_exports

if TYPE_CHECKING:
    from reflectorcli.asbuilt.compare import DEFAULT_TOLERANCE_M, AsBuiltCheck, compare_as_built, within_tolerance
    from reflectorcli.asbuilt.layout import as_built_layout, build_as_built, write_as_built_layout

__all__ = ["DEFAULT_TOLERANCE_M", "AsBuiltCheck", "compare_as_built", "within_tolerance", "as_built_layout",
           "build_as_built", "write_as_built_layout"]

# each submodule is imported on first use of one of its names (see reflectorcli._lazy)
__getattr__, __dir__ = lazy_exports(__name__, {
    "compare": ["DEFAULT_TOLERANCE_M", "AsBuiltCheck", "compare_as_built", "within_tolerance"],
    "layout": ["as_built_layout", "build_as_built", "write_as_built_layout"],
})
