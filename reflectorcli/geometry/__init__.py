"""Plane geometry every domain module shares: angles, sight lines, Fisher information, sensing.

- :mod:`.angles` wrapping angles to (-pi, pi]
- :mod:`.fisher` position information of range-bearing observations (CRLB)
- :mod:`.sight` obstacles as convex parts, sight lines and their shadows along a line
- :mod:`.sweep` the interval sweep (sets of intervals per owner, combined in one sort)
- :mod:`.visibility` the one sensing model (which reflectors a lidar sees, issue 12), shared by
  ``check``, the simulator and ``optimize``, one idea per module and every name re-exported:
  :mod:`.shapes` (reflectors, the lidar rule), :mod:`.pointrule` (from one pose),
  :mod:`.stretches` (rules 1-3 along a line), :mod:`.occlusion` (rules 4-5 along a line),
  :mod:`.echoes` (what a scan returns); :mod:`.visibility_brute` its sampled oracle
"""

from reflectorcli.geometry.visibility import (
    CYLINDER,
    FLAT,
    NEARER_TOL,
    REASONS,
    REFLECTOR_TYPES,
    T_TOL,
    LidarRule,
    Reflectors,
    Stretches,
    angular_spans,
    candidate_stretches,
    hidden_mask,
    hidden_pieces,
    sight_shadows,
    subtract_stretches,
    visibility_reasons,
    visible,
    visible_stretches,
)

__all__ = ["CYLINDER", "FLAT", "NEARER_TOL", "REASONS", "REFLECTOR_TYPES", "T_TOL", "LidarRule", "Reflectors",
           "Stretches", "angular_spans", "candidate_stretches", "hidden_mask", "hidden_pieces", "sight_shadows",
           "subtract_stretches", "visibility_reasons", "visible", "visible_stretches"]
