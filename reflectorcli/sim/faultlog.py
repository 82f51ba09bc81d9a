"""The run's fault table (``run --json`` ``faults``): each fault, when and where it happened, how
long the AGV took to notice it, and how it ended.

The run loop writes it: it sees the truth (when a slip or a kidnap happened) and the software's
events (a mismatch, a lost event, a confirmed reset, a relocalization, a safe stop). A fault is
*detected* at the first mismatch or lost event after it; it is *recovered* when the reset or
relocalization that followed put the estimate within 0.1 m of the truth (false on a wrong
reset or a safe stop); a fault the AGV never had to act on (a small slip its filter absorbed, a
vest, a forklift) is recovered when the run ends with every goal reached on the road.
"""

from __future__ import annotations

from typing import Any

__all__ = ["FaultLog"]


def _r(v: float, nd: int = 4) -> float:
    return round(float(v), nd)


class FaultLog:
    """Faults in the order they happened (world faults first, at their times)."""

    def __init__(self) -> None:
        self.rows: list[dict[str, Any]] = []
        #: some fault is still open (the hot loop reads this, not the rows)
        self.pending = False

    def _add(self, row: dict[str, Any]) -> None:
        row.setdefault("detected_after_s", None)
        row.setdefault("recovered", None)
        self.rows.append(row)
        self.pending = True

    def slip(self, t: float, faults: Any) -> None:
        _t, x, y = faults.slipped[-1]
        self._add({"kind": "slip", "t_s": _r(t, 3), "at": [_r(x), _r(y)]})

    def kidnap(self, t: float, at: tuple[float, float], announced: bool) -> None:
        self._add({"kind": "kidnap", "t_s": _r(t, 3), "at": [_r(at[0]), _r(at[1])], "announced": announced})

    def world(self, faults: Any, world: Any) -> None:
        """The world's faults (movers, degraded and knocked reflectors) at their times."""
        xy = world.xy if world is not None else None
        for m in faults.movers:
            self._add({"kind": "mover", "id": m.id, "t_s": _r(m.start, 3),
                       "at": [_r(m.path[0, 0]), _r(m.path[0, 1])], "reflective": m.reflective})
        for j, scale in faults.degraded.items():
            self._add({"kind": "degraded", "id": world.ids[j] if world is not None else str(j), "t_s": 0.0,
                       "at": [_r(xy[j, 0]), _r(xy[j, 1])] if xy is not None else None, "range_scale": scale})
        for j, at_s, dx, dy in faults.knocked:
            self._add({"kind": "knocked", "id": world.ids[j] if world is not None else str(j), "t_s": _r(at_s, 3),
                       "at": [_r(xy[j, 0]), _r(xy[j, 1])] if xy is not None else None, "moved_m": [dx, dy]})
        self.rows.sort(key=lambda r: r["t_s"])

    def detected(self, t: float) -> None:
        """A mismatch or lost event at ``t``: the open faults that had happened are detected."""
        for row in self.rows:
            if row["recovered"] is None and row["detected_after_s"] is None and row["t_s"] <= t + 1e-9:
                row["detected_after_s"] = _r(max(t - row["t_s"], 0.0), 3) + 0.0

    def resolved(self, t: float, ok: bool) -> None:
        """A reset, a relocalization (``ok``: to the truth) or a safe stop (not ``ok``) at ``t``:
        the detected faults are closed."""
        for row in self.rows:
            if row["recovered"] is None and row["detected_after_s"] is not None:
                row["recovered"] = ok
        self.pending = any(r["recovered"] is None for r in self.rows)

    def finish(self, run_ok: bool) -> list[dict[str, Any]]:
        """The table at the end of the run: the faults still open end as the run did."""
        for row in self.rows:
            if row["recovered"] is None:
                row["recovered"] = run_ok
        self.pending = False
        return self.rows
