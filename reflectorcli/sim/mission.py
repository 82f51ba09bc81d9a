"""Mission files: load, check against the map, route, override.

:func:`load_mission` reads a mission file (CONTRACT.md), validates it against
:class:`~reflectorcli.model.schema.MissionFile`, loads its map (relative to the mission file) and the
layout (generated from the map unless the mission names a layout file), and checks what the
schema cannot: the start node exists, is a calibration node and serves the start case; every goal
exists and is reachable along roads; the lidar's scan period fits the time step; the simulated
time is bounded. Every problem is reported with the mission file's line.

The result is a frozen, picklable :class:`Mission` (it travels to process pools and Dask
workers). :meth:`Mission.with_overrides` changes settings by dotted path, re-validated.
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from reflectorcli.io.yamlio import Marked, load_marked
from reflectorcli.model import budget as _budget
from reflectorcli.model.layout import Layout, load_layout
from reflectorcli.model.schema import MissionFile, deprecated_keys, validate
from reflectorcli.model.topology import Topology, load_map
from reflectorcli.planning.placement import generate_layout

from ..errors import InputError, Issue, did_you_mean, format_path

__all__ = ["MAX_STEPS", "Straight", "Road", "TRANSIENT_M", "Leg", "goal_path", "goal_jobs", "Mission", "load_mission", "override_paths", "plan_legs"]

#: Simulations longer than this many steps are refused (a typo in dt_s or max_time_s would hang).
MAX_STEPS = _budget.CAPS["simulated steps"].cap


@dataclass(frozen=True)
class Straight:
    """One straight stretch of a leg: from ``a`` to ``b`` along x (axis 0) or y (axis 1)."""

    a: tuple[float, float]
    b: tuple[float, float]
    #: direction of travel, radians (0, pi/2, pi, -pi/2)
    heading: float
    #: road width along this stretch (the narrowest road it runs on)
    width: float
    #: road ids it runs on, in order
    roads: tuple[str, ...]

    @property
    def length(self) -> float:
        return abs(self.b[0] - self.a[0]) + abs(self.b[1] - self.a[1])


#: a straight's first and last metre are transients (after a turn, braking): not "on straights"
TRANSIENT_M = 1.0


class Road:
    """The frame of one straight: start ``a``, unit direction ``(cx, cy)``, half width, and the
    along-road interval ``[s_lo, s_hi]`` that counts as "on straights"."""

    __slots__ = ("heading", "ax", "ay", "cx", "cy", "length", "half_width", "s_lo", "s_hi")

    def __init__(self, straight: Straight) -> None:
        self.heading = hs = straight.heading
        # roads are axis-parallel; rounded floats: cheaper products, the same values
        self.cx, self.cy = float(round(math.cos(hs))), float(round(math.sin(hs)))
        self.ax, self.ay = straight.a
        self.length = straight.length
        self.half_width = 0.5 * straight.width
        self.s_lo, self.s_hi = TRANSIENT_M, self.length - TRANSIENT_M

    def offset(self, x: float, y: float) -> float:
        """Lateral offset of ``(x, y)`` from the centre line, left positive."""
        return -(x - self.ax) * self.cy + (y - self.ay) * self.cx

    def along(self, x: float, y: float) -> float:
        """Distance of ``(x, y)`` along the road from its start."""
        return (x - self.ax) * self.cx + (y - self.ay) * self.cy


@dataclass(frozen=True)
class Leg:
    """From one goal (or the start) to the next, as straights joined by turns on the spot."""

    index: int
    start: str
    goal: str
    nodes: tuple[str, ...]
    straights: tuple[Straight, ...]
    #: the job the leg belongs to (0 unless the mission chains ``jobs``)
    job: int = 0

    @property
    def length(self) -> float:
        return sum(s.length for s in self.straights)


@dataclass(frozen=True)
class Mission:
    """A checked mission: the file's settings, its map, layout and routed legs."""

    spec: MissionFile
    path: Path
    topo: Topology
    layout: Layout
    legs: tuple[Leg, ...]
    #: the mission file's text with line marks, so that overrides report located errors
    marked: Marked = field(repr=False, compare=False)
    #: settings changed from the file, by dotted path (what :meth:`with_overrides` applied)
    overrides: tuple[tuple[str, Any], ...] = ()
    #: simulator parts built on first use (lidar visibility cells, localizer); not pickled
    cache: dict[Any, Any] = field(default_factory=dict, repr=False, compare=False)
    # ---- world: what the lidar sees when it is not the plan (reflectorcli.sim.world)
    #: the ``world.layout`` file's layout (as built), None for the plan itself
    world_layout: Layout | None = None
    #: the ``world.obstacles`` (unmapped, they block the laser)
    world_obstacles: tuple[Any, ...] = ()
    #: located warnings about the file (deprecated keys), for the command to show
    warnings: tuple[Issue, ...] = field(default=(), compare=False)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["cache"] = {}
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def input_files(self) -> tuple[Path, ...]:
        """Every file this mission reads: itself, its map and its layout file (when it names one)."""
        files = [self.path]
        if self.topo.source:
            files.append(Path(self.topo.source))
        if self.spec.layout is not None:
            files.append(_resolve(self.path, self.spec.layout))
        if self.spec.world.layout is not None:  # the world's as-built layout
            files.append(_resolve(self.path, self.spec.world.layout))
        return tuple(files)

    @property
    def seed(self) -> int:
        return self.spec.seed

    @property
    def start_corners(self) -> Any:
        """Indices into the layout of the start node's corner reflectors (four on a plain road)."""
        return self.corners_of(self.spec.start.node)

    def corners_of(self, node_id: str) -> Any:
        """Indices into the layout of a node's corner reflectors (four on a plain road)."""
        import numpy as np

        from reflectorcli.model.layout import MERGE_TOL
        from reflectorcli.planning.placement import corner_spots

        known = self.cache.setdefault("corners", {})  # every calibration asks again
        if node_id in known:
            return known[node_id]
        node = self.topo.node(node_id)
        spot_xy, _, spot_node, _ = corner_spots(self.topo)
        spots = spot_xy[spot_node == self.topo.node_index[node.lattice_id]]
        if not len(spots) or not len(self.layout):
            out = np.zeros(0, dtype=np.int64)
        else:
            d, k = self.layout.tree.query(spots)
            out = np.unique(np.asarray(k)[np.asarray(d) <= MERGE_TOL]).astype(np.int64)
        known[node_id] = out
        return out

    @property
    def route_length(self) -> float:
        return sum(leg.length for leg in self.legs)

    def with_overrides(self, overrides: Mapping[str, Any]) -> Mission:
        """A copy with settings changed by dotted path into the mission file, re-validated.

        ``{"control.pid.kp": 2.0, "vehicle.wheel_radius_mismatch": 0.01}``. An unknown path or an
        invalid value raises :class:`InputError` located at the mission file's line.
        """
        if not overrides:
            return self
        data = self.spec.model_dump(mode="python")
        issues: list[Issue] = []
        for dotted, value in overrides.items():
            problem = _set_path(data, str(dotted), value)
            if problem is not None:
                issues.append(Issue(self.marked.file, self.marked.line(_split(str(dotted))), str(dotted),
                                    problem[0], problem[1]))
        if issues:
            raise InputError(issues)
        marked = Marked(self.marked.file, data, self.marked.lines)
        try:
            spec = validate(MissionFile, marked)
        except InputError as exc:
            raise InputError([_as_override(i) for i in exc.issues]) from None
        merged = dict(self.overrides)
        merged.update({str(k): v for k, v in overrides.items()})
        reload_map = spec.map != self.spec.map or spec.layout != self.spec.layout
        topo, layout = (None, None) if reload_map else (self.topo, self.layout)
        mission = _build(spec, self.path, marked, topo, layout)
        # same map and layout: the visibility cells and the localizer still hold
        cache = self.cache if not reload_map else {}
        return replace(mission, overrides=tuple(sorted(merged.items(), key=lambda kv: kv[0])), cache=cache)


def _as_override(issue: Issue) -> Issue:
    return replace(issue, message=f"{issue.message} (after overrides)")


def _split(dotted: str) -> tuple[str | int, ...]:
    parts: list[str | int] = []
    for p in dotted.split("."):
        parts.append(int(p) if p.isdigit() else p)
    return tuple(parts)


def _set_path(data: dict[str, Any], dotted: str, value: Any) -> tuple[str, str | None] | None:
    """Set ``data[a][b]... = value``; a (message, hint) when the path does not exist."""
    parts = _split(dotted)
    if not parts or any(p == "" for p in parts):
        return "not a setting path", "write dotted keys, e.g. control.pid.kp"
    cur: Any = data
    for k, part in enumerate(parts):
        last = k == len(parts) - 1
        if isinstance(cur, dict):
            if part not in cur:
                choices = [".".join(map(str, (*parts[:k], c))) for c in cur]
                guess = did_you_mean(dotted, choices) or did_you_mean(str(part), list(cur))
                where = format_path(parts[:k]) if k else "the mission file"
                hint = f"did you mean '{guess}'?" if guess else f"keys in {where}: {', '.join(map(str, cur))}"
                return f"unknown setting '{part}'", hint
        elif isinstance(cur, list):
            if not isinstance(part, int) or not 0 <= part < len(cur):
                return f"no item {part} in this list ({len(cur)} items)", None
        else:
            return f"'{format_path(parts[:k])}' is a value, not a section", None
        if last:
            cur[part] = copy.deepcopy(value)
        else:
            nxt = cur[part]
            if nxt is None:
                return f"'{format_path(parts[:k + 1])}' is not set in this mission", None
            cur = nxt
    return None


def override_paths(spec: MissionFile) -> list[str]:
    """Every dotted path a mission accepts in :meth:`Mission.with_overrides` (leaf settings)."""
    out: list[str] = []

    def walk(value: Any, prefix: str) -> None:
        if isinstance(value, dict) and value:
            for k, v in value.items():
                walk(v, f"{prefix}.{k}" if prefix else str(k))
        else:
            out.append(prefix)

    walk(spec.model_dump(mode="python"), "")
    return out


# ----------------------------------------------------------------------------- loading


def load_mission(path: str | os.PathLike[str]) -> Mission:
    """Read and check the mission at ``path``; :class:`InputError` with located issues on any problem."""
    marked = load_marked(path, what="mission file", example_key="name")
    if "roads" in marked.data and "grid" in marked.data and "goals" not in marked.data and "jobs" not in marked.data:
        raise InputError.single(marked.file, "this is a map file, not a mission file", path="<file>",
                                hint="a mission names its map with 'map: ../maps/FILE.yaml' and lists goals")
    try:
        spec = validate(MissionFile, marked)
    except InputError as schema_error:
        # report unknown start and goal nodes too, when the map itself can be read: all at once
        more = _node_issues_of_raw(marked, Path(path)) + _issues_beside(schema_error, marked, Path(path))
        if more:
            raise InputError([*schema_error.issues, *more]) from None
        raise
    return replace(_build(spec, Path(path), marked, None, None), warnings=deprecated_keys(MissionFile, marked))


def _issues_beside(schema_error: InputError, marked: Marked, path: Path) -> list[Issue]:
    """The semantic problems of a mission whose schema check failed (a bad start case beside a
    misspelt key): the keys in error are dropped, so their defaults apply, and the rest goes
    through the checks of :func:`_build`. Nothing when what is left is not a valid mission."""
    import re

    data = copy.deepcopy(marked.data)
    dropped: list[str] = []
    for issue in schema_error.issues:
        loc: list[str | int] = [int(i) if i else k for k, i in re.findall(r"([^.\[\]]+)|\[(\d+)\]", issue.path)]
        while loc and isinstance(loc[-1], int):  # drop the list's key, not one item (no shifting)
            loc.pop()
        parent: Any = data
        for part in loc[:-1]:
            parent = parent.get(part) if isinstance(parent, dict) else None
        if not loc or not isinstance(parent, dict) or loc[-1] not in parent:
            continue
        del parent[loc[-1]]
        dropped.append(format_path(loc))
    try:
        spec = MissionFile.model_validate(data)
        _build(spec, path, marked, None, None)
    except InputError as exc:
        return [i for i in exc.issues
                if not any(i.path == d or i.path.startswith((d + ".", d + "[")) for d in dropped)]
    except Exception:  # what is left is not a mission (a required key in error): the schema errors stand
        return []
    return []


def _node_issues_of_raw(marked: Marked, path: Path) -> list[Issue]:
    data = marked.data
    ref = data.get("map")
    if not isinstance(ref, str) or not ref:
        return []
    map_path = _resolve(path, ref)
    if not map_path.is_file():
        return [marked.issue(("map",), f"map file '{ref}' does not exist (looked for {map_path})",
                             "the map path is relative to the mission file")]
    try:
        topo = load_map(map_path)
    except InputError:
        return []  # the map's own errors come when the mission is fixed; one file at a time
    issues: list[Issue] = []
    start = data.get("start")
    node = start.get("node") if isinstance(start, dict) else None
    if isinstance(node, str) and node not in topo.node_index:
        issues.append(marked.issue(("start", "node"), f"unknown node '{node}' in map '{topo.name}'",
                                   _node_hint(node, topo, None)))
    goals = data.get("goals")
    located: list[tuple[tuple[str | int, ...], Any]] = []
    if isinstance(goals, list):
        located += [(("goals", gi), g) for gi, g in enumerate(goals)]
    jobs = data.get("jobs")
    if isinstance(jobs, list):
        located += [(("jobs", ji, gi), g) for ji, job in enumerate(jobs) if isinstance(job, list)
                    for gi, g in enumerate(job)]
    for loc, goal in located:
        if isinstance(goal, str) and goal not in topo.node_index:
            issues.append(marked.issue(loc, f"unknown node '{goal}' in map '{topo.name}'", _node_hint(goal, topo, None)))
    return issues


def goal_path(spec: MissionFile, gi: int) -> tuple[str | int, ...]:
    """Where goal ``gi`` (into ``spec.goals``) is written in the file: ``goals.i`` or ``jobs.j.k``."""
    if spec.jobs is None:
        return ("goals", gi)
    for ji, job in enumerate(spec.jobs):
        if gi < len(job):
            return ("jobs", ji, gi)
        gi -= len(job)
    return ("jobs",)


def goal_jobs(spec: MissionFile) -> list[int]:
    """The job of each goal of ``spec.goals``."""
    if spec.jobs is None:
        return [0] * len(spec.goals or ())
    return [ji for ji, job in enumerate(spec.jobs) for _ in job]


def _resolve(base: Path, ref: str) -> Path:
    p = Path(ref)
    return p if p.is_absolute() else base.parent / p


def _build(spec: MissionFile, path: Path, marked: Marked, topo: Topology | None, layout: Layout | None) -> Mission:
    issues: list[Issue] = []
    if topo is None:
        map_path = _resolve(path, spec.map)
        if not map_path.is_file():
            what = "is a directory" if map_path.is_dir() else "does not exist"
            raise InputError([marked.issue(("map",), f"map file '{spec.map}' {what} (looked for {map_path})",
                                           "the map path is relative to the mission file")])
        topo = load_map(map_path)
        if spec.layout is not None:
            lay_path = _resolve(path, spec.layout)
            if not lay_path.is_file():
                raise InputError([marked.issue(("layout",), f"layout file '{spec.layout}' does not exist "
                                               f"(looked for {lay_path})",
                                               "the layout path is relative to the mission file")])
            layout = load_layout(lay_path)
            if layout.map_name != topo.name:
                issues.append(marked.issue(("layout",), f"layout is for map '{layout.map_name}', "
                                           f"the mission's map is '{topo.name}'"))
        else:
            layout = generate_layout(topo)
    assert layout is not None

    index = topo.node_index
    calib = set(layout.calibration_nodes)
    start = spec.start.node
    start_ok = True
    if start not in index:
        start_ok = False
        issues.append(marked.issue(("start", "node"), f"unknown node '{start}' in map '{topo.name}'",
                                   _node_hint(start, topo, layout)))
    else:
        sid = topo.node(start).id
        if sid not in calib:
            issues.append(marked.issue(
                ("start", "node"), f"start node '{start}' is not a calibration node: not all four of its "
                f"reflectors are placed", _calib_hint(topo, layout, start)))
        else:
            roles = layout.roles_of(sid)
            if spec.start.case not in roles:
                tag = {"charger": "charger", "previous_target": "station"}.get(spec.start.case, "")
                issues.append(marked.issue(
                    ("start", "case"), f"node '{start}' cannot serve the start case '{spec.start.case}'"
                    + (f" (it has no '{tag}' tag)" if tag else ""),
                    f"it serves: {', '.join(roles) or 'none'}"))
    for gi, goal in enumerate(spec.goals or ()):
        if goal not in index:
            issues.append(marked.issue(goal_path(spec, gi), f"unknown node '{goal}' in map '{topo.name}'",
                                       _node_hint(goal, topo, layout)))
    if spec.start.case != "return_path":
        for key in ("pose_error_m", "heading_error_deg"):
            if getattr(spec.start, key) is not None:
                issues.append(marked.issue(("start", key), f"'{key}' applies to the return-path start only "
                                           f"(this mission starts at the {spec.start.case.replace('_', ' ')})",
                                           "use start.case: return_path, or drop the key"))
    if spec.jobs is not None:
        for ji in range(1, len(spec.jobs)):
            prev = spec.jobs[ji - 1][-1]
            if prev in index and topo.node(prev).id not in calib:
                issues.append(marked.issue(("jobs", ji - 1, len(spec.jobs[ji - 1]) - 1),
                                           f"job {ji} starts at '{prev}', which is not a calibration node",
                                           "end each job (but the last) on a node with all four reflectors"))
    lid = topo.lidar
    if spec.sim.dt_s * lid.rate_hz > 1.0 + 1e-9:
        issues.append(marked.issue(("sim", "dt_s"), f"time step {spec.sim.dt_s:g} s is longer than the lidar's "
                                   f"scan period ({1 / lid.rate_hz:g} s at {lid.rate_hz:g} Hz)",
                                   "use a time step of at most one scan period"))
    for key in ("interference", "lidar_outages"):
        for zi, z in enumerate(getattr(spec.disturbance, key)):
            x0, y0, x1, y1 = z.rect
            if not (x0 < x1 and y0 < y1):
                issues.append(marked.issue(("disturbance", key, zi, "rect"), "rect is empty or inverted",
                                           "write [xmin, ymin, xmax, ymax] with xmin < xmax and ymin < ymax"))
    for dotted, bounds in spec.batch.randomize.items():
        loc = ("batch", "randomize", dotted)
        probe = spec.model_dump(mode="python")
        problem = _set_path(probe, dotted, bounds[0])
        if problem is not None:
            issues.append(marked.issue(loc, f"'{dotted}': {problem[0]}", problem[1]))
        elif bounds[0] > bounds[1]:
            issues.append(marked.issue(loc, f"range [{bounds[0]:g}, {bounds[1]:g}] is inverted",
                                       "write [low, high]"))
    # ---- world (reflectorcli.sim.truth.world)
    from .checks import world_issues
    from reflectorcli.model import budget

    budget.refuse_obstacles(spec.world.obstacles, marked, ("world", "obstacles"))
    budget.refuse(marked, ("world", "shiny"), "shiny spots", len(spec.world.shiny))
    budget.refuse(marked, ("disturbance", "movers"), "movers", len(spec.disturbance.movers))

    world_layout, world_obst, w_issues = world_issues(spec, path, marked, topo, layout, load_layout)
    issues += w_issues
    if not w_issues:
        from .checks import fault_issues

        n_goals = sum(len(j) for j in spec.jobs) if spec.jobs is not None else len(spec.goals or ())
        issues += fault_issues(spec, marked, topo, (world_layout or layout).ids, n_goals)
    if issues:
        raise InputError(issues)

    legs: tuple[Leg, ...] = ()
    if start_ok:
        legs, route_issues = plan_legs(topo, start, spec.goals or (), marked, spec=spec)
        issues += route_issues
    if issues:
        raise InputError(issues)
    mission = Mission(spec=spec, path=path, topo=topo, layout=layout, legs=legs, marked=marked,
                      world_layout=world_layout, world_obstacles=world_obst)
    steps = time_limit(mission) / spec.sim.dt_s
    if steps > MAX_STEPS:
        from reflectorcli.model import budget

        sim_loc = ("sim", "max_time_s") if spec.sim.max_time_s is not None else ("sim", "dt_s")
        budget.refuse(marked, sim_loc, "simulated steps", steps)
    return mission


def time_limit(mission: Mission) -> float:
    """Simulated seconds after which a run is stopped as failed."""
    sim = mission.spec.sim
    if sim.max_time_s is not None:
        return float(sim.max_time_s)
    v = mission.spec.vehicle
    turns = sum(len(leg.straights) for leg in mission.legs)
    turn_time = math.pi / math.radians(v.turn_rate_deg_s) + 2.0
    calib = mission.spec.localization.calibration_scans / mission.topo.lidar.rate_hz
    return float(2.0 * mission.route_length / v.slow_speed_mps + turns * (turn_time + 2 * v.speed_mps / v.accel_mps2)
                 + calib + 30.0)


def _node_hint(name: str, topo: Topology, layout: Layout | None) -> str:
    named = [n.id for n in topo.nodes if n.id != n.lattice_id]
    guess = did_you_mean(name, named) or did_you_mean(name, list(topo.node_index))
    if guess:
        return f"did you mean '{guess}'?"
    if named:
        return f"named nodes: {', '.join(named[:12])}{' …' if len(named) > 12 else ''}; unnamed nodes are n_<x>_<y>"
    return "unnamed nodes are called n_<x>_<y>, e.g. n_2_0"


def _calib_hint(topo: Topology, layout: Layout, start: str) -> str:
    node = topo.node(start)
    if not layout.calibration_nodes:
        return "the map has no calibration node; check omitted reflectors and obstacles"
    import numpy as np

    ids = list(layout.calibration_nodes)
    xy = np.array([(topo.node(n).x, topo.node(n).y) for n in ids])
    d = np.hypot(xy[:, 0] - node.x, xy[:, 1] - node.y)
    near = [ids[k] for k in np.argsort(d, kind="stable")[:3]]
    missing = [f"({d.x:g}, {d.y:g}) {d.reason}" for d in layout.dropped if d.node == node.id]
    text = f"nearest calibration nodes: {', '.join(near)}"
    if missing:
        text = f"missing corner reflector(s): {'; '.join(missing[:4])}; " + text
    return text


def plan_legs(topo: Topology, start: str, goals: Sequence[str], marked: Marked | None = None,
              spec: MissionFile | None = None) -> tuple[tuple[Leg, ...], list[Issue]]:
    """Shortest road routes from ``start`` through ``goals``, cut into straights at corners."""
    issues: list[Issue] = []
    legs: list[Leg] = []
    cur = topo.node(start).id
    for gi, goal in enumerate(goals):
        if goal not in topo.node_index:
            continue
        gid = topo.node(goal).id
        try:
            nodes = topo.route(cur, gid)
        except ValueError:
            msg = f"goal '{goal}' cannot be reached from '{cur}' along the roads"
            hint = "the road graph has separate parts; connect them with a road"
            if marked is not None:
                issues.append(marked.issue(goal_path(spec, gi) if spec is not None else ("goals", gi), msg, hint))
            else:
                issues.append(Issue("<mission>", 1, format_path(("goals", gi)), msg, hint))
            continue
        job = goal_jobs(spec)[gi] if spec is not None else 0
        legs.append(Leg(len(legs), cur, gid, tuple(nodes), _straights(topo, nodes), job))
        cur = gid
    return tuple(legs), issues


def _straights(topo: Topology, nodes: Sequence[str]) -> tuple[Straight, ...]:
    if len(nodes) < 2:
        return ()
    pts = [(topo.node(n).x, topo.node(n).y) for n in nodes]
    widths = _edge_widths(topo)
    out: list[Straight] = []
    k0 = 0
    for k in range(1, len(pts)):
        end = k == len(pts) - 1
        turn = not end and _dir(pts[k - 1], pts[k]) != _dir(pts[k], pts[k + 1])
        if end or turn:
            a, b = pts[k0], pts[k]
            dx, dy = _dir(a, b)
            seg_nodes = nodes[k0:k + 1]
            w = min(widths.get(frozenset((u, v)), (topo.road_width, ""))[0] for u, v in zip(seg_nodes, seg_nodes[1:]))
            roads: list[str] = []
            for u, v in zip(seg_nodes, seg_nodes[1:]):
                r = widths.get(frozenset((u, v)), (0.0, ""))[1]
                if r and (not roads or roads[-1] != r):
                    roads.append(r)
            out.append(Straight(a, b, math.atan2(dy, dx), w, tuple(roads)))
            k0 = k
    return tuple(out)


def _dir(p: tuple[float, float], q: tuple[float, float]) -> tuple[int, int]:
    dx, dy = q[0] - p[0], q[1] - p[1]
    return (int(math.copysign(1, dx)) if abs(dx) > 1e-9 else 0, int(math.copysign(1, dy)) if abs(dy) > 1e-9 else 0)


def _edge_widths(topo: Topology) -> dict[frozenset[str], tuple[float, str]]:
    """(width, road) of each lattice edge, by the pair of node ids (named where named)."""
    cache = topo.__dict__.get("_sim_edge_widths")
    if cache is not None:
        return cache  # type: ignore[no-any-return]
    out: dict[frozenset[str], tuple[float, str]] = {}
    for seg in topo.segments:
        ids = [topo.node(n).id for n in seg.nodes]
        for u, v in zip(ids, ids[1:]):
            key = frozenset((u, v))
            if key not in out or seg.width < out[key][0]:
                out[key] = (seg.width, seg.road)
    topo.__dict__["_sim_edge_widths"] = out
    return out
