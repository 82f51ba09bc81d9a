"""From what the lidar sees to where the AGV is.

- :mod:`.extract`   reflectors in a lidar sweep (threshold, clusters, fixed-radius circle fit)
- :mod:`.localizer` association, the paper's two-reflector fix, weighted least squares
- :mod:`.globalloc` global localization: constellation matching verified under the sensing rule
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from reflectorcli._lazy import lazy_exports

if TYPE_CHECKING:
    from reflectorcli.localize.globalloc import GlobalLocalizer, GlobalResult
    from reflectorcli.localize.localizer import REASONS, Fix, FixBatch, Localizer, two_reflector_fix

__all__ = ["REASONS", "Fix", "FixBatch", "GlobalLocalizer", "GlobalResult", "Localizer", "two_reflector_fix"]

# each submodule is imported on first use of one of its names (see reflectorcli._lazy)
__getattr__, __dir__ = lazy_exports(__name__, {
    "localizer": ["REASONS", "Fix", "FixBatch", "Localizer", "two_reflector_fix"],
    "globalloc": ["GlobalLocalizer", "GlobalResult"],
})
