"""The run's one set of counters, per leg: what the AGV's software did (scans, fixes, mismatch
events, resets, lost events, relocalizations) and what scoring against the truth found (wrong
associations, false and biased returns, fix errors, wrong resets).

Both sides of the simulator write here and nothing else keeps a count: the software
(:mod:`reflectorcli.sim.agv`) its own events, the run loop's scorer
(:mod:`reflectorcli.sim.scoring`) the truth's view. :class:`~reflectorcli.sim.result.RunResult`
sums them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["LegCounters"]


@dataclass(slots=True)
class LegCounters:
    """What happened in one leg (scans, fixes, events) and how it ended."""

    turns: int = 0
    fixes: int = 0
    scans: int = 0
    no_fix: int = 0
    false_returns: int = 0
    false_rejected: int = 0
    false_used: int = 0
    mismatch_events: int = 0
    slowdowns: int = 0
    recalibrations: int = 0
    kalman_rejected: int = 0
    #: sum of squared errors of the used fixes (reference point, against the truth), and the largest
    fix_err2: float = 0.0
    fix_err_max2: float = 0.0
    #: the paper's two-reflector fix beside the full fix (every few fixed scans)
    paper_scans: int = 0
    paper_fixes: int = 0
    paper_err2: float = 0.0
    full_err2: float = 0.0
    #: navigating on the paper's fix: scans with a full fix where the paper's fix was impossible
    paper_unavailable: int = 0
    #: agreeing fixes not fused: their innovation in pose and heading was beyond the 99.9 % gate
    fixes_gated: int = 0
    #: scans whose fix used a wrong reflector (truth from the world: reflectorcli.sim.world)
    wrong_associations: int = 0
    #: biased returns the lidar gave (rule 5's edges: a partly hidden reflector, a merged echo),
    #: and the fixes that used one
    edge_returns: int = 0
    edge_fixes: int = 0
    #: matches the software's edge guard left out of its fast fixes
    edge_guarded: int = 0
    #: fixes taken whose error against the truth lies outside their own 3-sigma ellipse (99.7 %)
    fix_outliers: int = 0
    #: the software counted itself lost (an unconfirmed reset, refused scans, an announced kidnap)
    lost_events: int = 0
    #: standing global localizations: a unique answer (the estimate reset), or ambiguous
    reloc_ok: int = 0
    reloc_ambiguous: int = 0
    #: resets the global localizer refused as the fixes' error (its answer was the estimate)
    resets_refused: int = 0
    #: resets and relocalizations to a pose further than 0.1 m from the truth (scoring)
    wrong_resets: int = 0
    distance: float = 0.0
    time: float = 0.0
    final_error: float = math.nan
    reached: bool = False
    on_road: bool = True


