"""Road-centring schemes: the names a mission's ``control.scheme`` and ``run --scheme`` take.

Defined once in :mod:`reflectorcli.model.vocab`; this module keeps the old import path.
"""

from __future__ import annotations

from reflectorcli.model.vocab import SCHEME_NAMES, Scheme

__all__ = ["Scheme", "SCHEME_NAMES"]
