"""The schema of map files, as code.

Pydantic models with unknown keys rejected; :func:`validate` turns every pydantic error into a
located :class:`~reflectorcli.errors.Issue` ("did you mean" for misspelt keys) and reports them
all at once. Units are those of the file (metres, degrees); conversion to SI radians happens
once, in :mod:`reflectorcli.model.topology`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, Literal, TypeVar

from annotated_types import Len
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    Strict,
    ValidationError,
    model_validator,
)

from reflectorcli.errors import InputError, Issue, did_you_mean, format_path
from reflectorcli.io.yamlio import Marked
from reflectorcli.model.vocab import (
    DropReason,
    FixKind,
    LayoutKind,
    MountKind,
    ObstacleKind,
    ReflectorType,
    SchemeName,
    Side,
    StartCase,
)
from reflectorcli.units import MAX_COORD_M

__all__ = [
    "Num",
    "Point",
    "Id",
    "Repeat",
    "GridSpec",
    "NodeSpec",
    "RoadSpec",
    "ObstacleSpec",
    "ReferenceSpec",
    "ExtraReflectorSpec",
    "ReflectorSpec",
    "LidarSpec",
    "InterferenceSpec",
    "MountSpec",
    "MapFile",
    "SurveySpec",
    "MapLidarPart",
    "Strict_",
    "validate",
    "Deprecated",
    "deprecated_fields",
    "deprecated_keys",
    "LayoutReflectorSpec",
    "LayoutDroppedSpec",
    "StartNodeSpec",
    "LayoutFile",
]

#: A finite number; integers are accepted, strings and booleans are not.
Num = Annotated[float, Strict(), Field(allow_inf_nan=False)]
PosNum = Annotated[float, Strict(), Field(gt=0, allow_inf_nan=False)]
NonNegNum = Annotated[float, Strict(), Field(ge=0, allow_inf_nan=False)]
#: ``[x, y]`` in metres.
#: Map coordinates: finite and within 1,000 km of the origin, so that distances stay exact in
#: float64 arithmetic (a fuzzed 1e308 would overflow the first squared distance).
Coord = Annotated[float, Strict(), Field(ge=-MAX_COORD_M, le=MAX_COORD_M, allow_inf_nan=False)]
Point = Annotated[list[Coord], Len(2, 2)]


def Range(lo: float, hi: float, *, lo_open: bool = False) -> Any:
    """A finite number within a stated physical range, ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``)."""
    if lo_open:
        return Annotated[float, Strict(), Field(gt=lo, le=hi, allow_inf_nan=False)]
    return Annotated[float, Strict(), Field(ge=lo, le=hi, allow_inf_nan=False)]


# Physical ranges of the map's numbers (issue 26): far beyond any site, never NaN, inf or 1e308.
#: road widths, grid spacings: 1 cm to 100 m
Spacing = Range(0.01, 100)
Width = Range(0, 100, lo_open=True)
#: a reflector's diameter or a tape's width: up to 2 m
ReflectorSize = Range(0, 2, lo_open=True)
#: mounting heights, setbacks: up to 20 m
Height = Range(0, 20)
Setback = Range(0, 10)
#: ranges of a lidar: up to 1 km
LidarRange = Range(0, 1000, lo_open=True)
#: noise: 0 (exact) or a standard deviation below 1 m (range) or 10 degrees (bearing)
RangeNoise = Annotated[float, Strict(), Field(ge=0, lt=1, allow_inf_nan=False)]
BearingNoise = Annotated[float, Strict(), Field(ge=0, lt=10, allow_inf_nan=False)]
#: the lidar ahead of (or behind) the vehicle's reference point: within 10 m
MountOffset = Range(-10, 10)
#: headings, facings: one turn either way
Angle = Range(-360, 360)
#: a candidate every pitch_m along a mount: 1 cm to 1 km
Pitch = Range(0.01, 1000)
#: Identifiers: letters, digits, ``_ . -``; must not start with a dot or dash.
Id = Annotated[str, Strict(), Field(pattern=r"^[A-Za-z0-9_][A-Za-z0-9_.\-]*$", max_length=64)]


class Strict_(BaseModel):
    """Base of every file model: unknown keys are errors, values are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True, defer_build=True)


class Repeat(Strict_):
    """``repeat: {count: N, step: [dx, dy]}``: N copies, each shifted by one more step."""

    count: Annotated[int, Strict(), Field(ge=1, le=100_000)]
    step: Point


class GridSpec(Strict_):
    spacing_m: Spacing  # type: ignore[valid-type]
    origin: Point = [0.0, 0.0]


class NodeSpec(Strict_):
    id: Id
    at: Point
    tags: list[Annotated[str, Strict()]] = []


class RoadSpec(Strict_):
    id: Id
    points: Annotated[list[Point], Len(2, 10_000)]
    width_m: Width | None = None  # type: ignore[valid-type]
    repeat: Repeat | None = None


class ObstacleSpec(Strict_):
    id: Id
    kind: ObstacleKind = "other"
    rect: Annotated[list[Coord], Len(4, 4)] | None = None
    polygon: Annotated[list[Point], Len(3, 10_000)] | None = None
    repeat: Repeat | None = None

    @model_validator(mode="after")
    def _one_shape(self) -> ObstacleSpec:
        if (self.rect is None) == (self.polygon is None):
            raise ValueError("give exactly one of 'rect' or 'polygon'")
        return self


class ReferenceSpec(Strict_):
    id: Id
    at: Point
    #: a row of marks (rack uprights, building columns): copies ``id``, ``id.1``, ... as for roads
    repeat: Repeat | None = None


#: an angle of incidence: above 0, at most 90 degrees
Incidence = Annotated[float, Strict(), Field(gt=0, le=90, allow_inf_nan=False)]


class ExtraReflectorSpec(Strict_):
    id: Id
    at: Point
    #: its own shape (default: the map's ``reflectors:`` section)
    type: ReflectorType | None = None
    diameter_m: ReflectorSize | None = None  # type: ignore[valid-type]
    width_m: ReflectorSize | None = None  # type: ignore[valid-type]
    #: a flat reflector's normal, degrees (0 = +x, counter-clockwise)
    facing_deg: Angle | None = None  # type: ignore[valid-type]


class ReflectorSpec(Strict_):
    diameter_m: ReflectorSize = 0.08  # type: ignore[valid-type]
    height_m: Height = 0.2  # type: ignore[valid-type]
    setback_m: Setback = 0.0  # type: ignore[valid-type]
    omit: list[Point] = []
    extra: list[ExtraReflectorSpec] = []
    #: the default shape: ``cylinder`` (``diameter_m``) or ``flat`` (tape, ``width_m``, facing its road)
    type: ReflectorType = "cylinder"
    width_m: ReflectorSize | None = None  # type: ignore[valid-type]
    #: a flat reflector returns light only within this angle of its normal
    max_incidence_deg: Incidence = 60.0

    @model_validator(mode="after")
    def _flat_sizes(self) -> ReflectorSpec:
        if self.type == "flat" and self.width_m is None:
            raise ValueError("type 'flat' needs width_m (the tape's width)")
        for k, e in enumerate(self.extra):
            kind = e.type or self.type
            if kind == "flat":
                if e.width_m is None and self.width_m is None:
                    raise ValueError(f"extra[{k}] ('{e.id}'): a flat reflector needs width_m")
                if e.facing_deg is None:
                    raise ValueError(f"extra[{k}] ('{e.id}'): a flat reflector needs facing_deg (its normal)")
            elif e.width_m is not None or e.facing_deg is not None:
                raise ValueError(f"extra[{k}] ('{e.id}'): width_m and facing_deg are for flat reflectors")
        return self


class LidarSpec(Strict_):
    max_range_m: LidarRange = 30.0  # type: ignore[valid-type]
    min_range_m: Range(0, 100) = 0.1  # type: ignore[valid-type]
    #: angular step of the beams: 0.001 to 10 degrees
    resolution_deg: Range(0.001, 10) = 0.25  # type: ignore[valid-type]
    range_noise_m: RangeNoise = 0.01
    bearing_noise_deg: BearingNoise = 0.1
    rate_hz: Range(0, 1000, lo_open=True) = 10.0  # type: ignore[valid-type]
    mount_x_m: MountOffset = 0.3  # type: ignore[valid-type]
    #: field of view, centred on the lidar's forward axis
    fov_deg: Annotated[float, Strict(), Field(gt=0, le=360, allow_inf_nan=False)] = 360.0
    #: beam footprint at range d: beam_width_m + d * divergence_mrad / 1000
    beam_width_m: Range(0, 1) = 0.0  # type: ignore[valid-type]
    divergence_mrad: Range(0, 100) = 0.0  # type: ignore[valid-type]
    #: the range at which the map's reflectors are detected (datasheet); default max_range_m
    reflector_range_m: LidarRange | None = None  # type: ignore[valid-type]

    @model_validator(mode="after")
    def _range_order(self) -> LidarSpec:
        if self.min_range_m >= self.max_range_m:
            raise ValueError("min_range_m must be smaller than max_range_m")
        for key, value, unit in (("range_noise_m", self.range_noise_m, "m"), ("bearing_noise_deg", self.bearing_noise_deg, "deg")):
            if 0 < value < 1e-6:  # 1 / noise**2 weighs a fix: below a micro-unit it overflows
                raise ValueError(f"{key} of {value:g} {unit} is below 1e-6: give 0 (exact data) or at least 1e-6")
        return self


class InterferenceSpec(Strict_):
    id: Id
    rect: Annotated[list[Coord], Len(4, 4)]
    false_per_scan: Range(0, 1000) = 1.0  # type: ignore[valid-type]


class SurveySpec(Strict_):
    """What the survey sheets may ask of an installer."""

    #: longest tie (tape or laser distance meter) from a reference point to a reflector, metres
    max_tie_m: Range(0, 1000, lo_open=True) = 30.0  # type: ignore[valid-type]


class MountSpec(Strict_):
    """A place where reflectors may be mounted (issue 14): candidates for ``optimize``.

    A polyline (``points``) gives a candidate every ``pitch_m`` along it, from its first point;
    ``at`` gives one. Flat reflectors face away from the surface they are on (``facing_deg``
    overrides).
    """

    id: Id
    kind: MountKind = "other"
    points: Annotated[list[Point], Len(2, 10_000)] | None = None
    at: Point | None = None
    pitch_m: Pitch | None = None  # type: ignore[valid-type]
    type: ReflectorType | None = None
    diameter_m: ReflectorSize | None = None  # type: ignore[valid-type]
    width_m: ReflectorSize | None = None  # type: ignore[valid-type]
    facing_deg: Angle | None = None  # type: ignore[valid-type]

    @model_validator(mode="after")
    def _one_place(self) -> MountSpec:
        if (self.points is None) == (self.at is None):
            raise ValueError("give exactly one of 'points' (a polyline) or 'at' (one spot)")
        if self.points is not None and self.pitch_m is None:
            raise ValueError("a polyline mount needs pitch_m (a candidate every pitch_m along it)")
        if self.at is not None and self.pitch_m is not None:
            raise ValueError("pitch_m is for polyline mounts ('points'), not for one spot ('at')")
        return self


class MapLocalizationSpec(Strict_):
    """What the layout must allow the AGV's localization (issue 25)."""

    #: every road pose must be unique: ``check`` makes ambiguous stretches gaps (``--require-unique``)
    require_unique: Annotated[bool, Strict()] = False


class MapFile(Strict_):
    name: Annotated[str, Strict(), Field(min_length=1)]
    grid: GridSpec
    road_width_m: Width = 1.0  # type: ignore[valid-type]
    nodes: list[NodeSpec] = []
    roads: Annotated[list[RoadSpec], Len(1, 100_000)]
    obstacles: list[ObstacleSpec] = []
    references: list[ReferenceSpec] = []
    reflectors: ReflectorSpec = ReflectorSpec()
    lidar: LidarSpec = LidarSpec()
    interference: list[InterferenceSpec] = []
    survey: SurveySpec = SurveySpec()
    #: candidate mounting places for ``optimize`` and spots it must use (an existing installation)
    mounts: list[MountSpec] = []
    keep: list[Point] = []
    localization: MapLocalizationSpec = MapLocalizationSpec()


class MapLidarPart(BaseModel):
    """A map file read for its lidar section only: the keys that make it a map must be there and
    the lidar section must be valid; roads, obstacles and the rest are not looked at."""

    model_config = ConfigDict(extra="ignore", frozen=True, defer_build=True)

    name: Any
    grid: Any
    roads: Any
    lidar: LidarSpec = LidarSpec()


@dataclass(frozen=True)
class Deprecated:
    """Marks a field as kept for older files only: still accepted, never read, and warned about
    (located, with the way on) by :func:`deprecated_keys`. Use as ``Annotated[T, Deprecated(...)]``."""

    #: why the key no longer does anything
    why: str
    #: what to do instead
    way_on: str


def deprecated_fields(model: type[BaseModel]) -> dict[str, Deprecated]:
    """The fields of ``model`` (not of nested models) marked :class:`Deprecated`."""
    out: dict[str, Deprecated] = {}
    for name, info in model.model_fields.items():
        for meta in info.metadata:
            if isinstance(meta, Deprecated):
                out[name] = meta
    return out


def deprecated_keys(model: type[BaseModel], marked: Marked) -> tuple[Issue, ...]:
    """A located warning for each deprecated key present in ``marked.data`` (a file that
    :func:`validate` accepted against ``model``), in file order.

    >>> from reflectorcli.io.yamlio import Marked
    >>> m = Marked("m.yaml", {"localization": {"fix_gain": 0.5}}, {(): 1, ("localization", "fix_gain"): 7})
    >>> [f"{i.line} {i.path}" for i in deprecated_keys(MissionFile, m)]
    ['7 localization.fix_gain']
    """
    found: list[Issue] = []

    def walk(cls: type[BaseModel], data: Any, loc: tuple[str | int, ...]) -> None:
        if isinstance(data, list):
            for k, item in enumerate(data):
                walk(cls, item, (*loc, k))
            return
        if not isinstance(data, dict):
            return
        old = deprecated_fields(cls)
        for key, value in data.items():
            info = cls.model_fields.get(key)
            if info is None:
                continue
            if key in old:
                found.append(marked.issue((*loc, key), f"'{key}' is deprecated: {old[key].why}", old[key].way_on))
                continue
            inner = _innermost_model(info.annotation)
            if inner is not None:
                walk(inner, value, (*loc, key))

    walk(model, marked.data, ())
    return tuple(sorted(found))



M = TypeVar("M", bound=BaseModel)

_TYPE_WORDS = {
    "float_type": "a number",
    "int_type": "a whole number",
    "string_type": "a string",
    "list_type": "a list",
    "dict_type": "a mapping",
    "model_type": "a mapping",
    "model_attributes_type": "a mapping",
    "bool_type": "true or false",
}


def _fields_of(model: type[BaseModel], loc: tuple[str | int, ...]) -> list[str]:
    """Field names of the (nested) model that owns ``loc``'s last key."""
    current: Any = model
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        fields = getattr(current, "model_fields", None)
        if not fields or part not in fields:
            return []
        ann = fields[part].annotation
        current = _innermost_model(ann)
        if current is None:
            return []
    fields = getattr(current, "model_fields", None)
    return list(fields) if fields else []


def _innermost_model(ann: Any) -> type[BaseModel] | None:
    """The model inside an annotation such as ``list[RoadSpec] | None``."""
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return ann
    for arg in getattr(ann, "__args__", ()) or ():
        found = _innermost_model(arg)
        if found is not None:
            return found
    return None


def _clean_loc(loc: tuple[Any, ...]) -> tuple[str | int, ...]:
    # pydantic adds union-branch tags such as 'list[...]' or 'function-after[...]' to locs
    out: list[str | int] = []
    for part in loc:
        if isinstance(part, str) and ("[" in part or part.startswith("function-")):
            continue
        out.append(part)
    return tuple(out)


def _message(err: dict[str, Any], model: type[BaseModel], loc: tuple[str | int, ...]) -> tuple[str, str | None]:
    kind = err["type"]
    if kind == "extra_forbidden":
        key = str(loc[-1]) if loc else "?"
        choices = _fields_of(model, loc)
        guess = did_you_mean(key, choices)
        if guess:
            return f"unknown key '{key}' (did you mean '{guess}'?)", None
        hint = f"allowed keys here: {', '.join(choices)}" if choices else None
        return f"unknown key '{key}'", hint
    if kind == "missing":
        return f"missing required key '{loc[-1]}'", None
    if kind in _TYPE_WORDS:
        got = err.get("input")
        hint = None
        if isinstance(got, str) and "number" in _TYPE_WORDS[kind]:
            try:
                float(got)
                hint = ("YAML reads an exponent without a decimal point and sign as text: write e.g. 1.0e+3, "
                        "not 1e3")
            except ValueError:
                pass
        return f"expected {_TYPE_WORDS[kind]}, got {_describe(got)}", hint
    if kind == "finite_number":
        return "must be a finite number (not NaN or infinity)", None
    if kind in ("too_short", "too_long"):
        ctx = err.get("ctx", {})
        lo, hi = ctx.get("min_length"), ctx.get("max_length")
        n = ctx.get("actual_length")
        want = f"exactly {lo}" if lo == hi else (f"at least {lo}" if kind == "too_short" else f"at most {hi}")
        hint = "a point is [x, y]; a rect is [xmin, ymin, xmax, ymax]" if loc and loc[-1] in ("at", "rect", "step", "origin") or (
            len(loc) >= 2 and loc[-2] in ("points", "polygon", "omit")
        ) else None
        return f"needs {want} items, has {n}", hint
    if kind == "literal_error":
        expected = err.get("ctx", {}).get("expected", "")
        got = err.get("input")
        guess = did_you_mean(str(got), [e.strip(" '") for e in str(expected).replace(" or ", ",").split(",")])
        msg = f"must be one of {expected}, got {_describe(got)}"
        return msg + (f" (did you mean '{guess}'?)" if guess else ""), None
    if kind == "string_pattern_mismatch":
        return "not a valid id: use letters, digits, '_', '.', '-'", None
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        ctx = err.get("ctx", {})
        op = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}[kind]
        bound = next(iter(ctx.values()), "?")
        return f"must be {op} {bound}, got {_describe(err.get('input'))}", None
    if kind == "value_error":
        return str(err.get("ctx", {}).get("error", err["msg"])), None
    msg = str(err["msg"])
    return msg[0].lower() + msg[1:], None


def _describe(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    if isinstance(value, bool):
        return f"{str(value).lower()} (a boolean)"
    if isinstance(value, (int, float)):
        return f"{value!r} (a number)"
    if isinstance(value, str):
        short = value if len(value) <= 30 else value[:27] + "..."
        return f"'{short}' (a string)"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a mapping"
    return type(value).__name__


def validate(model: type[M], marked: Marked) -> M:
    """Validate ``marked.data`` against ``model``; all problems at once as :class:`InputError`."""
    try:
        return model.model_validate(marked.data)
    except ValidationError as exc:
        errors = [(dict(e), _clean_loc(tuple(e["loc"]))) for e in exc.errors(include_url=False)]
        # A misspelt key also makes the right one "missing": report the misspelling only.
        guessed = set()
        for err, loc in errors:
            if err["type"] == "extra_forbidden" and loc:
                guess = did_you_mean(str(loc[-1]), _fields_of(model, loc))
                if guess:
                    guessed.add((*loc[:-1], guess))
        issues: list[Issue] = []
        for err, loc in errors:
            if err["type"] == "missing" and loc in guessed:
                continue
            message, hint = _message(err, model, loc)
            issues.append(Issue(marked.file, marked.line(loc), format_path(loc), message, hint))
        raise InputError(issues) from None



# ----------------------------------------------------------------------------- layout files


class LayoutReflectorSpec(Strict_):
    id: Annotated[str, Strict(), Field(min_length=1, max_length=64)]
    x: Coord
    y: Coord
    road: Annotated[str, Strict()] | None = None
    node: Annotated[str, Strict()] | None = None
    side: Side = "surveyed"


class LayoutDroppedSpec(Strict_):
    x: Coord
    y: Coord
    reason: DropReason
    road: Annotated[str, Strict()]
    node: Annotated[str, Strict()]
    by: Annotated[str, Strict()] | None = None


class StartNodeSpec(Strict_):
    node: Annotated[str, Strict()]
    roles: list[StartCase]


class LayoutFile(Strict_):
    """A layout written by ``reflectorcli layout -o`` (or an as-built layout from ``survey``)."""

    kind: LayoutKind
    version: Literal[1]
    map_name: Annotated[str, Strict()]
    map: Annotated[str, Strict()] | None = None
    #: the layout's content version (``Layout.map_version``), written for the fleet's map id;
    #: informative only: it is recomputed from the reflectors on load
    map_version: Annotated[str, Strict()] | None = None
    diameter_m: ReflectorSize  # type: ignore[valid-type]
    height_m: Height = 0.2  # type: ignore[valid-type]
    calibration_nodes: list[Annotated[str, Strict()]] = []
    start_nodes: list[StartNodeSpec] = []
    reflectors: list[LayoutReflectorSpec]
    dropped: list[LayoutDroppedSpec] = []
    #: where an optimized layout came from (map, settings, bound); informative only
    provenance: dict[str, Any] | None = None


# ============================================================================= mission files
# (issue 5, the mission runner: this section is owned by reflectorcli/sim; keep map models above)

__all__ += [
    "MissionStartSpec",
    "VehicleSpec",
    "SensorsSpec",
    "LimitSpec",
    "PidSpec",
    "KalmanSpec",
    "ControlSpec",
    "LocalizationSpec",
    "OutageSpec",
    "DisturbanceSpec",
    "SimSpec",
    "BatchSpec",
    "ShinySpec",
    "WorldSpec",
    "MissionFile",
]

Prob = Annotated[float, Strict(), Field(ge=0, le=1, allow_inf_nan=False)]
#: Relative errors (wheel radius), e.g. 0.01 for one per cent; kept well below 1.
RelErr = Annotated[float, Strict(), Field(gt=-0.2, lt=0.2, allow_inf_nan=False)]
NodeRef = Annotated[str, Strict(), Field(min_length=1, max_length=64)]
#: Speeds of a warehouse AGV: positive and below 10 m/s.
Speed = Annotated[float, Strict(), Field(gt=0, le=10, allow_inf_nan=False)]


def _bounded(lo: float, hi: float, *, lo_open: bool = False) -> Any:
    if lo_open:
        return Annotated[float, Strict(), Field(gt=lo, le=hi, allow_inf_nan=False)]
    return Annotated[float, Strict(), Field(ge=lo, le=hi, allow_inf_nan=False)]


class MissionStartSpec(Strict_):
    """Where the task starts: a calibration node, in one of the method's three start cases."""

    case: StartCase
    node: NodeRef
    #: the AGV's heading on the node; default: along the first road of the route
    heading_deg: _bounded(-360, 360) | None = None  # type: ignore[valid-type]
    #: return path only: the dead-reckoned pose's error on arrival, [dx, dy] in the map frame
    pose_error_m: Annotated[list[_bounded(-5, 5)], Len(2, 2)] | None = None  # type: ignore[valid-type]
    #: return path only: the dead-reckoned heading's error on arrival, left positive
    heading_error_deg: _bounded(-45, 45) | None = None  # type: ignore[valid-type]
    #: a failed calibration at the start node ends the run, unless this says to go on from the
    #: node's pose as assumed (issue 23)
    assume_pose: Annotated[bool, Strict()] = False


class VehicleSpec(Strict_):
    speed_mps: Speed = 1.0
    slow_speed_mps: Speed = 0.3
    accel_mps2: _bounded(0, 10, lo_open=True) = 0.5  # type: ignore[valid-type]
    turn_rate_deg_s: _bounded(0, 720, lo_open=True) = 60.0  # type: ignore[valid-type]
    turn_accel_deg_s2: _bounded(0, 3600, lo_open=True) = 120.0  # type: ignore[valid-type]
    wheel_base_m: _bounded(0.05, 5) = 0.5  # type: ignore[valid-type]
    #: the right wheel is this much larger than the odometer believes (0.01 = 1 %)
    wheel_radius_mismatch: RelErr = 0.0
    #: both wheels are this much larger than the odometer believes (wear, load): odometer error
    wheel_radius_error: RelErr = 0.0
    #: the vehicle turns this much per metre driven, left positive (caster, axle misalignment)
    heading_bias_deg_per_m: _bounded(-10, 10) = 0.0  # type: ignore[valid-type]
    #: first-order lag from commanded to actual turn rate (inertia)
    steering_lag_s: _bounded(0, 5) = 0.2  # type: ignore[valid-type]
    #: lateral offset at the start, left positive
    initial_offset_m: _bounded(-0.5, 0.5) = 0.0  # type: ignore[valid-type]
    #: heading error at the start, degrees, left positive
    initial_heading_error_deg: _bounded(-10, 10) = 0.0  # type: ignore[valid-type]
    #: the drive closes a PI loop on the gyro's turn rate (false: the open drive of earlier versions)
    yaw_rate_loop: Annotated[bool, Strict()] = True
    yaw_rate_kp: _bounded(0, 100) = 0.5  # type: ignore[valid-type]
    yaw_rate_ki_per_s: _bounded(0, 1000) = 5.0  # type: ignore[valid-type]

    @model_validator(mode="after")
    def _speeds(self) -> VehicleSpec:
        if self.slow_speed_mps > self.speed_mps:
            raise ValueError(f"slow_speed_mps ({self.slow_speed_mps:g}) must not exceed speed_mps ({self.speed_mps:g})")
        return self


class SensorsSpec(Strict_):
    compass_noise_deg: _bounded(0, 30) = 0.5  # type: ignore[valid-type]
    compass_bias_deg: _bounded(-30, 30) = 0.0  # type: ignore[valid-type]
    gyro_noise_deg_s: _bounded(0, 30) = 0.1  # type: ignore[valid-type]
    gyro_bias_deg_s: _bounded(-30, 30) = 0.0  # type: ignore[valid-type]
    #: relative noise of each odometer increment
    odometer_noise: _bounded(0, 0.5) = 0.001  # type: ignore[valid-type]
    #: probability that a visible reflector is missed in a scan
    miss_prob: Prob = 0.0


class LimitSpec(Strict_):
    gain_deg_per_m: _bounded(0, 1000, lo_open=True) = 10.0  # type: ignore[valid-type]
    deadband_m: _bounded(0, 1) = 0.03  # type: ignore[valid-type]
    #: the correction angle is set back to 0 once the offset is within this of the centre (or crosses it)
    release_m: _bounded(0, 1) = 0.005  # type: ignore[valid-type]
    max_deflection_deg: _bounded(0, 90, lo_open=True) = 15.0  # type: ignore[valid-type]


class PidSpec(Strict_):
    """Gains of the discrete PID (per scan); defaults tuned on the example missions."""

    kp: _bounded(0, 1000) = 4.0  # type: ignore[valid-type]
    ki: _bounded(0, 1000) = 0.05  # type: ignore[valid-type]
    kd: _bounded(0, 1000) = 5.0  # type: ignore[valid-type]
    unit_deflection_deg_per_m: _bounded(0, 1000, lo_open=True) = 10.0  # type: ignore[valid-type]
    max_deflection_deg: _bounded(0, 90, lo_open=True) = 15.0  # type: ignore[valid-type]


class KalmanSpec(Strict_):
    """The optimised scheme's filter on the lidar offset and heading error."""

    #: random walk of the offset, metres per square-root metre driven
    offset_noise_m: _bounded(0, 1) = 0.002  # type: ignore[valid-type]
    #: random walk of the heading error, degrees per square-root metre driven
    heading_noise_deg: _bounded(0, 90) = 0.3  # type: ignore[valid-type]
    #: measurements further than this many standard deviations from the prediction are rejected
    gate_sigma: _bounded(0, 100, lo_open=True) = 3.5  # type: ignore[valid-type]


class ControlSpec(Strict_):
    #: auto: limit when the map's spacing_m >= 1.0, else pid; none: heading hold only (diagnostics)
    scheme: SchemeName = "auto"
    #: inner heading loop: commanded turn rate per radian of heading error
    heading_gain_per_s: _bounded(0, 100, lo_open=True) = 3.0  # type: ignore[valid-type]
    limit: LimitSpec = LimitSpec()
    pid: PidSpec = PidSpec()
    kalman: KalmanSpec = KalmanSpec()


class LocalizationSpec(Strict_):
    mismatch_threshold_m: _bounded(0, 10, lo_open=True) = 0.05  # type: ignore[valid-type]
    #: kept for older files; the estimator (an EKF) weighs each fix by its covariance instead
    fix_gain: Annotated[_bounded(0, 1, lo_open=True), Deprecated(  # type: ignore[valid-type]
        "ignored since the estimator became an EKF, which weighs each fix by its covariance",
        "delete the key; to trust fixes less, raise sensors' noise or lower localization.max_fix_std_m")] = 0.5
    #: scans averaged for the calibration at the start node
    calibration_scans: Annotated[int, Strict(), Field(ge=1, le=100)] = 5
    #: fixes whose position standard deviation exceeds this are not used
    max_fix_std_m: _bounded(0, 10, lo_open=True) = 0.05  # type: ignore[valid-type]
    #: kept for older files; the estimator (an EKF) weighs the compass by its noise instead
    compass_time_constant_s: Annotated[_bounded(0, 1000, lo_open=True), Deprecated(  # type: ignore[valid-type]
        "ignored since the estimator became an EKF, which weighs the compass by its noise",
        "delete the key; the compass is weighed by sensors.compass_noise_deg")] = 2.0
    #: what the AGV navigates on: the full least-squares fix, or the paper's two-reflector fix
    fix: FixKind = "full"
    #: a fix is a mismatch when it is further than mismatch_threshold_m from the estimate and its
    #: innovation's squared Mahalanobis distance (2 dof) exceeds this (13.8: 99.9 %)
    mismatch_gate_chi2: _bounded(0, 1e6) = 13.8  # type: ignore[valid-type]
    #: estimate the odometer's scale (wheel radius error) beside the biases
    estimate_odometer_scale: Annotated[bool, Strict()] = True
    #: leave out of the fix the reflectors the sensing rule predicts, from the estimate and the plan,
    #: to return a biased echo (partly hidden by a nearer one, or merged with a neighbour)
    edge_guard: Annotated[bool, Strict()] = True
    #: the prediction's beam footprint is widened by this (metres), for the estimate's own error
    edge_guard_margin_m: _bounded(0, 1) = 0.02  # type: ignore[valid-type]
    #: faults (issue 20): confirm a dead-reckoning reset globally, and when lost localize
    #: globally standing; false keeps the paper's mismatch path as it is
    relocalize: Annotated[bool, Strict()] = True
    #: the largest slip the software believes credible (the search radius beyond its uncertainty)
    max_slip_m: _bounded(0, 100, lo_open=True) = 0.3  # type: ignore[valid-type]
    #: consecutive scans whose fix is refused before the AGV counts itself lost
    lost_after_refused: Annotated[int, Strict(), Field(ge=1, le=10_000)] = 5


class OutageSpec(Strict_):
    """A zone where the lidar sees no reflector (dust, a door left open, a blind spot)."""

    id: Id
    rect: Annotated[list[Coord], Len(4, 4)]


class SlipSpec(Strict_):
    """An unsensed jump of the true pose (vehicle frame: dx forward, dy left) when the vehicle
    passes ``at`` (within 0.1 m) or has driven ``at_m`` metres; odometer and gyro miss it."""

    at: Point | None = None
    at_m: _bounded(0, 1e6) | None = None  # type: ignore[valid-type]
    dx_m: _bounded(-100, 100) = 0.0  # type: ignore[valid-type]
    dy_m: _bounded(-100, 100) = 0.0  # type: ignore[valid-type]
    dheading_deg: _bounded(-180, 180) = 0.0  # type: ignore[valid-type]


class KidnapSpec(Strict_):
    """The vehicle carried while stopped after its goal number ``after_goal`` (1: the first)."""

    after_goal: Annotated[int, Strict(), Field(ge=1, le=10_000)]
    to: Annotated[list[_bounded(-MAX_COORD_M, MAX_COORD_M)], Len(3, 3)]  # type: ignore[valid-type]
    #: the software is told its pose is unknown (power-on, manual mode, e-stop)
    announced: Annotated[bool, Strict()] = False


class MoverSpec(Strict_):
    """A person or forklift that blocks the laser, moving along ``path`` (a disc ``size_m`` wide)."""

    id: Id
    path: Annotated[list[Point], Len(1, 10_000)]
    speed_mps: _bounded(0, 20) = 1.0  # type: ignore[valid-type]
    size_m: _bounded(0.01, 20, lo_open=True) = 0.5  # type: ignore[valid-type]
    start_s: _bounded(0, 86_400) = 0.0  # type: ignore[valid-type]
    #: back and forth along the path for ever (false: stops at its end)
    loop: Annotated[bool, Strict()] = False
    #: returns like a reflector (a safety vest)
    reflective: Annotated[bool, Strict()] = False


class DisturbanceSpec(Strict_):
    #: multiplies the map's interference (sunlight) false returns per scan
    sunlight_scale: _bounded(0, 100) = 1.0  # type: ignore[valid-type]
    #: extra interference zones, as in the map
    interference: list[InterferenceSpec] = []
    lidar_outages: list[OutageSpec] = []
    #: faults that lose the pose (issue 20)
    slips: Annotated[list[SlipSpec], Len(0, 10_000)] = []
    kidnaps: Annotated[list[KidnapSpec], Len(0, 1_000)] = []
    movers: Annotated[list[MoverSpec], Len(0, 1_000)] = []


class SimSpec(Strict_):
    dt_s: _bounded(0.001, 0.2) = 0.02  # type: ignore[valid-type]
    #: simulated time limit; default from the route length at slow speed
    max_time_s: _bounded(0, 86_400, lo_open=True) | None = None  # type: ignore[valid-type]
    #: a goal counts as reached when the vehicle stops this close to its node
    goal_tolerance_m: _bounded(0, 1, lo_open=True) = 0.05  # type: ignore[valid-type]


class BatchSpec(Strict_):
    """Monte Carlo settings (``reflectorcli batch``): dotted override path -> ``[low, high]``."""

    randomize: dict[Annotated[str, Strict()], Annotated[list[Range(-1e6, 1e6)], Len(2, 2)]] = {}  # type: ignore[valid-type]


# ---- world: what the lidar sees when it is not the plan (issue 12 item 3; reflectorcli.sim.world)
class ShinySpec(Strict_):
    """A persistent false reflector at a fixed spot (a polished column, a safety vest on a rack)."""

    at: Point
    #: its apparent width (seen as a disc of this diameter)
    width_m: _bounded(0.005, 2, lo_open=True) = 0.08  # type: ignore[valid-type]


class DegradedSpec(Strict_):
    id: Id
    range_scale: _bounded(0, 1) = 0.5  # type: ignore[valid-type]


class KnockedSpec(Strict_):
    id: Id
    at_s: _bounded(0, 86_400) = 0.0  # type: ignore[valid-type]
    dx_m: _bounded(-100, 100) = 0.0  # type: ignore[valid-type]
    dy_m: _bounded(-100, 100) = 0.0  # type: ignore[valid-type]


class WorldSpec(Strict_):
    """What the lidar sees; the AGV's software keeps the plan (the mission's map and layout)."""

    #: an as-built layout file (relative to the mission file): the reflectors as mounted
    layout: Annotated[str, Strict(), Field(min_length=1)] | None = None
    #: standard deviation of a random placement error per reflector (seeded, a stream of its own)
    install_error_m: _bounded(0, 1) = 0.0  # type: ignore[valid-type]
    #: reflectors fallen or removed (ids of the world's layout)
    missing: Annotated[list[Id], Len(0, 100_000)] = []
    shiny: Annotated[list[ShinySpec], Len(0, 10_000)] = []
    #: unmapped obstacles (pallets) that block the laser, as the map's obstacles
    obstacles: Annotated[list[ObstacleSpec], Len(0, 100_000)] = []
    #: dirty reflectors: seen only up to this share of the reflector range
    degraded: Annotated[list[DegradedSpec], Len(0, 100_000)] = []
    #: reflectors knocked during the run: moved by (dx, dy) at time at_s
    knocked: Annotated[list[KnockedSpec], Len(0, 100_000)] = []


class MissionFile(Strict_):
    """A mission file (``missions/*.yaml``), CONTRACT.md."""

    name: Annotated[str, Strict(), Field(min_length=1)]
    #: map file, relative to the mission file
    map: Annotated[str, Strict(), Field(min_length=1)]
    #: optional layout file (e.g. as built), relative to the mission file; default: the map's plan
    layout: Annotated[str, Strict(), Field(min_length=1)] | None = None
    seed: Annotated[int, Strict(), Field(ge=0, lt=2**63)] = 0
    start: MissionStartSpec
    #: node ids visited in order; or ``jobs``: chained jobs, each a list of goals (then ``goals`` is
    #: filled in as all the jobs' goals in order)
    goals: Annotated[list[NodeRef], Len(1, 10_000)]
    jobs: Annotated[list[Annotated[list[NodeRef], Len(1, 10_000)]], Len(1, 1000)] | None = None
    vehicle: VehicleSpec = VehicleSpec()
    sensors: SensorsSpec = SensorsSpec()
    control: ControlSpec = ControlSpec()
    localization: LocalizationSpec = LocalizationSpec()
    disturbance: DisturbanceSpec = DisturbanceSpec()
    sim: SimSpec = SimSpec()
    batch: BatchSpec = BatchSpec()
    world: WorldSpec = WorldSpec()

    @model_validator(mode="before")
    @classmethod
    def _goals_from_jobs(cls, data: Any) -> Any:
        # with jobs, goals are all the jobs' goals in order; malformed jobs get their own located
        # error, and a placeholder keeps 'goals' from being reported missing beside it
        if isinstance(data, dict) and data.get("jobs") is not None and "goals" not in data:
            jobs = data["jobs"]
            ok = isinstance(jobs, list) and all(isinstance(j, list) for j in jobs)
            flat = [g for j in jobs for g in j] if ok else []
            data = {**data, "goals": flat if flat and all(isinstance(g, str) for g in flat) else ["-"]}
        return data

    @model_validator(mode="after")
    def _goals_match_jobs(self) -> MissionFile:
        if self.jobs is not None and list(self.goals) != [g for job in self.jobs for g in job]:
            raise ValueError("give either 'goals' or 'jobs', not both")
        return self
