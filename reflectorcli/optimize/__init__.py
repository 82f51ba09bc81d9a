"""Design: the fewest reflectors that still pass the coverage proof (issue 14).

- :mod:`.solver` candidates (placement rule, mounts, keep), the set multi-cover integer program
  (scipy.optimize.milp, HiGHS), the occlusion and geometry repair with ``check`` as verifier
- :mod:`.output` the optimized layout file with its provenance
"""

from reflectorcli.optimize.output import layout_text, write_optimized
from reflectorcli.optimize.solver import (
    Candidates,
    OptimizeResult,
    Settings,
    Uncovered,
    candidates_of,
    optimize_layout,
    optimize_unique,
)

__all__ = ["Candidates", "OptimizeResult", "Settings", "Uncovered", "candidates_of", "layout_text",
           "optimize_layout", "optimize_unique", "write_optimized"]
