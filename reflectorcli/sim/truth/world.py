"""The world the lidar sees, when it is not the plan (issue 12, item 3).

A mission's ``world:`` section says how the site differs from the plan the AGV's software
keeps: an as-built layout file (``layout``), a seeded random placement error per reflector
(``install_error_m``), reflectors fallen or removed (``missing``), persistent false reflectors
at fixed spots (``shiny``: a polished column, a safety vest) and unmapped obstacles
(``obstacles``: pallets) that block the laser. The simulator's lidar and the beam renderer of the
bag writer read the :class:`World`; the localizer keeps the plan.

The placement error is drawn from the run's seed on a stream of its own
(:data:`WORLD_STREAM`), so it changes neither the sensor noise nor with the other settings, and a
mission without a ``world:`` section sees the plan exactly (same bytes out as before).

>>> import numpy as np
>>> xy = np.array([[0.0, 0.5], [1.0, 0.5]])
>>> w = build_world(xy, ("A", "B"), radius=0.04, install_error=0.0, missing=("B",), shiny=((2.0, 0.5, 0.1),),
...                 seed=7)
>>> w.ids, w.plan_index.tolist(), w.summary()["missing"], w.summary()["shiny"]
(('A', 'shiny.1'), [0, -1], 1, 1)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray


__all__ = ["WORLD_STREAM", "MOVED_TOL_M", "World", "build_world", "mission_world"]

#: spawn key of the placement-error stream ("WORL"): apart from the run's three noise streams
WORLD_STREAM = 0x574F524C
#: a reflector counts as moved when it stands further than this from its planned spot
MOVED_TOL_M = 1e-3


@dataclass(frozen=True)
class World:
    """Reflectors as the lidar sees them, with the truth kept for scoring.

    ``plan_index[i]`` is the plan's index of world reflector ``i``, -1 for one the plan does not
    have (a shiny spot, an unexpected reflector of the as-built layout).
    """

    xy: NDArray[np.float64]
    ids: tuple[str, ...]
    plan_index: NDArray[np.int64]
    #: per reflector: radius of the disc the laser sees
    radius: NDArray[np.float64]
    #: per reflector: a shiny spot (a false reflector) rather than a mounted one
    shiny_mask: NDArray[np.bool_]
    #: the unmapped obstacles (the map's own are the plan's)
    obstacles: tuple[shapely.Polygon, ...] = ()
    moved: int = 0
    missing: tuple[str, ...] = ()
    unexpected: int = 0
    #: what the world was built from (for caches keyed by it)
    key: tuple[Any, ...] = field(default=(), compare=False)

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def is_plan(self) -> bool:
        return self.key == ("plan",)

    def summary(self) -> dict[str, Any]:
        """``run --json``'s ``world``: counts of moved, missing and shiny reflectors."""
        return {"moved": self.moved, "missing": len(self.missing), "shiny": int(self.shiny_mask.sum()),
                "unexpected": self.unexpected, "obstacles": len(self.obstacles),
                "missing_ids": list(self.missing)}


def build_world(plan_xy: NDArray[np.float64], plan_ids: Sequence[str], *, radius: float,
                as_built: tuple[Sequence[str], NDArray[np.float64]] | None = None, install_error: float = 0.0,
                missing: Sequence[str] = (), shiny: Sequence[tuple[float, float, float]] = (),
                obstacles: Sequence[shapely.Polygon] = (), seed: int = 0) -> World:
    """The world from the plan and the perturbations; ``shiny`` holds ``(x, y, width)``.

    The placement error is one normal draw per coordinate of every reflector of the base (plan or
    as-built) in file order, before the missing ones are taken out: removing a reflector does not
    move the others.
    """
    plan_xy = np.asarray(plan_xy, dtype=float).reshape(-1, 2)
    ids = list(as_built[0]) if as_built is not None else list(plan_ids)
    xy = (np.asarray(as_built[1], dtype=float).reshape(-1, 2) if as_built is not None else plan_xy).copy()
    if install_error > 0 and len(xy):
        rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(WORLD_STREAM,)))
        xy += rng.normal(0.0, float(install_error), size=xy.shape)
    index = {rid: k for k, rid in enumerate(plan_ids)}
    gone = set(missing)
    keep = [k for k, rid in enumerate(ids) if rid not in gone]
    ids = [ids[k] for k in keep]
    xy = xy[keep]
    plan_index = np.array([index.get(rid, -1) for rid in ids], dtype=np.int64)
    known = plan_index >= 0
    d = np.hypot(*(xy[known] - plan_xy[plan_index[known]]).T) if known.any() else np.zeros(0)
    moved = int(np.count_nonzero(d > MOVED_TOL_M))
    missing_ids = tuple(rid for rid in plan_ids if rid in gone or (as_built is not None and rid not in set(ids)))
    n_ref = len(ids)
    for k, (sx, sy, _w) in enumerate(shiny, start=1):
        ids.append(f"shiny.{k}")
    if shiny:
        xy = np.vstack([xy, np.array([(s[0], s[1]) for s in shiny], dtype=float)])
        plan_index = np.concatenate([plan_index, np.full(len(shiny), -1, dtype=np.int64)])
    radii = np.concatenate([np.full(n_ref, float(radius)), np.array([s[2] / 2.0 for s in shiny], dtype=float)])
    shiny_mask = np.zeros(len(ids), dtype=bool)
    shiny_mask[n_ref:] = True
    plain = as_built is None and install_error == 0 and not gone and not shiny and not obstacles
    key: tuple[Any, ...] = ("plan",) if plain else ("world", int(seed), float(install_error), len(ids),
                                                    float(np.round(xy.sum(), 9)) if len(xy) else 0.0,
                                                    len(obstacles))
    return World(xy=np.ascontiguousarray(xy), ids=tuple(ids), plan_index=plan_index, radius=radii,
                 shiny_mask=shiny_mask, obstacles=tuple(obstacles), moved=moved, missing=missing_ids,
                 unexpected=int(np.count_nonzero(plan_index[:n_ref] < 0)), key=key)


def mission_world(mission: Any, seed: int | None = None) -> World:
    """The world of ``mission`` for a run with ``seed`` (default the mission's), cached on it."""
    seed = mission.seed if seed is None else int(seed)
    w = mission.spec.world
    key = ("world", seed, float(w.install_error_m))
    cached = mission.cache.get(key)
    if cached is not None:
        return cached  # type: ignore[no-any-return]
    plan = mission.layout
    as_built = mission.world_layout
    world = build_world(plan.xy, plan.ids, radius=plan.diameter / 2.0,
                        as_built=(as_built.ids, as_built.xy) if as_built is not None else None,
                        install_error=float(w.install_error_m), missing=tuple(w.missing),
                        shiny=tuple((s.at[0], s.at[1], s.width_m) for s in w.shiny),
                        obstacles=mission.world_obstacles, seed=seed)
    for k in [k for k in mission.cache if isinstance(k, tuple) and k and k[0] == "world"]:
        del mission.cache[k]  # one world at a time (a batch draws one per run)
    mission.cache[key] = world
    return world
