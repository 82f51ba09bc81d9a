"""PID tuning by the paper's procedure (METHOD.md §5), automated in the simulator.

The paper tunes by hand: **Kp alone** first, raised until the response is fast enough without
oscillating; then a **small Ki**, raised slowly until the residual offset and the oscillation die
out; then **Kd**, from small to larger, against the lag a loaded vehicle's inertia adds. This
module does the same on ladders of candidate values, stage by stage, and keeps a value only when
it improves the score by a margin (1 %): each stage raises its gain until the score has got
worse for ``patience`` consecutive values (a value that changes nothing lets it go on) or the
ladder ends.

A candidate is scored over several seeds (the same seeds for every candidate, so candidates are
compared on the same noise) and the mission's disturbances, including the random ranges of its
``batch.randomize`` section, so the gains hold beyond one run. Measurement noise punishes
aggressive gains through the tracking error itself, and the score adds a control-effort term
(how much the steering works) and a penalty for runs that fail. Everything is deterministic:
same mission, same seeds, same steps and gains.

The tuned gains are finally checked against the mission's own on *held-out* seeds the tuner never
used (``before`` and ``after``). :func:`write_gains` writes them into a copy of the mission file,
changing only the gains (and, when needed, the scheme and relative paths) and keeping every
other line, comment and layout of the file.
"""

from __future__ import annotations

import copy
import math
import os
import re
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from reflectorcli.errors import InputError, UsageError
from reflectorcli.io.files import atomic_write
from reflectorcli.studies.batch import (
    check_overrides,
    plan_runs,
    randomize_spec,
    run_batch,
)
from reflectorcli.studies.records import RunRecord, RunTask

__all__ = [
    "STAGES",
    "LADDERS",
    "CHECK_SEED_OFFSET",
    "FAIL_PENALTY_M",
    "Gains",
    "Evaluation",
    "TuneStep",
    "TuneResult",
    "tune_task",
    "evaluate",
    "tune",
    "gains_yaml",
    "write_gains",
]

STAGES = ("kp", "ki", "kd")
#: Candidate values of each gain, in the order the paper raises them (small to large).
LADDERS: dict[str, tuple[float, ...]] = {
    "kp": (0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0, 32.0, 48.0, 64.0),
    "ki": (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0),
    "kd": (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0),
}
#: Held-out seeds start this far from the mission seed, disjoint from the tuning seeds.
CHECK_SEED_OFFSET = 1_000_000
#: Score added (metres) for a run that does not reach its goals on the road, or raises.
FAIL_PENALTY_M = 0.5
#: A gain is kept only when it lowers the score by at least this fraction.
MIN_IMPROVEMENT = 0.01


@dataclass(frozen=True, order=True)
class Gains:
    """PID gains of the road-centring controller."""

    kp: float
    ki: float
    kd: float

    def overrides(self) -> dict[str, float]:
        return {"control.pid.kp": self.kp, "control.pid.ki": self.ki, "control.pid.kd": self.kd}

    def with_(self, stage: str, value: float) -> Gains:
        return replace(self, **{stage: float(value)})

    def to_json(self) -> dict[str, float]:
        return {"kp": self.kp, "ki": self.ki, "kd": self.kd}


@dataclass(frozen=True)
class Evaluation:
    """Gains scored over a set of seeds: mean tracking figures, effort, failures and the score."""

    gains: Gains
    runs: int
    ok: int
    errors: int
    cross_track_rms_m: float
    cross_track_p95_m: float
    cross_track_max_m: float
    heading_rms_deg: float
    position_rms_m: float
    effort: float
    score: float

    def figures(self) -> dict[str, Any]:
        """The ``before``/``after``/step figures of ``tune --json`` (None where no run gave one)."""
        def j(v: float) -> float | None:
            return v if math.isfinite(v) else None

        return {
            "cross_track_rms_m": j(self.cross_track_rms_m),
            "cross_track_p95_m": j(self.cross_track_p95_m),
            "cross_track_max_m": j(self.cross_track_max_m),
            "heading_rms_deg": j(self.heading_rms_deg),
            "position_rms_m": j(self.position_rms_m),
            "effort_deg_per_m": j(self.effort),
            "score": j(self.score),
            "runs": self.runs,
            "ok": self.ok,
            "errors": self.errors,
        }


@dataclass(frozen=True)
class TuneStep:
    """One candidate of one stage and whether it became the current gains."""

    stage: str
    value: float
    evaluation: Evaluation
    accepted: bool

    def to_json(self) -> dict[str, Any]:
        return {"stage": self.stage, "value": self.value, **self.evaluation.figures(),
                **{f"gains_{k}": v for k, v in self.evaluation.gains.to_json().items()},
                "accepted": self.accepted}


@dataclass(frozen=True)
class TuneResult:
    """The outcome of :func:`tune`."""

    start: Gains
    gains: Gains
    #: the mission's own gains and the tuned ones on the held-out seeds (None if interrupted first)
    before: Evaluation | None
    after: Evaluation | None
    #: the mission's own gains on the tuning seeds (the reference the stages must beat)
    start_on_tuning: Evaluation | None
    steps: tuple[TuneStep, ...]
    runs: int
    seeds: tuple[int, ...]
    check_seeds: tuple[int, ...]
    interrupted: bool
    wall_time_s: float
    #: the stages found nothing better than the mission's own gains, which are kept
    kept_start: bool = False

    @property
    def improvement(self) -> float | None:
        """Relative reduction of cross-track RMS on the held-out seeds (0.2 = 20 % lower)."""
        if self.before is None or self.after is None or self.before.cross_track_rms_m <= 0:
            return None
        return 1.0 - self.after.cross_track_rms_m / self.before.cross_track_rms_m

    def to_json(self) -> dict[str, Any]:
        """The CONTRACT ``tune --json`` object (with extra fields)."""
        return {
            **self.gains.to_json(),
            "before": self.before.figures() if self.before else None,
            "after": self.after.figures() if self.after else None,
            "runs": self.runs,
            "steps": [s.to_json() for s in self.steps],
            "start": self.start.to_json(),
            "start_on_tuning_seeds": self.start_on_tuning.figures() if self.start_on_tuning else None,
            "kept_start": self.kept_start,
            "improvement": self.improvement,
            "seeds": list(self.seeds),
            "check_seeds": list(self.check_seeds),
            "interrupted": self.interrupted,
            "wall_time_s": self.wall_time_s,
        }


def tune_task(mission: Any, task: RunTask) -> RunRecord:
    """One tuning run (module level: it goes to pools and Dask workers). The run's summary
    gains a ``control`` section with the steering effort measured on its trace:
    ``correction_tv_deg_per_m``, how many degrees the heading correction changes per metre
    driven (its total variation: every zig-zag counts), and ``correction_rms_deg``."""
    t0 = time.perf_counter()
    try:
        from reflectorcli.sim import simulate

        m = mission.with_overrides(dict(task.overrides)) if task.overrides else mission
        result = simulate(m, seed=task.seed, scheme=task.scheme, record_trace=True)
        summary = result.summary()
        corr = np.degrees(np.asarray(result.trace["correction_rad"], dtype=float)) if result.trace is not None else np.zeros(0)
        corr = corr[np.isfinite(corr)]
        dist = float(summary.get("distance_m") or 0.0)
        tv = float(np.abs(np.diff(corr)).sum()) / dist if dist > 0 and corr.size > 1 else 0.0
        rms = float(np.sqrt(np.mean(corr * corr))) if corr.size else 0.0
        summary["control"] = {"correction_tv_deg_per_m": round(tv, 6), "correction_rms_deg": round(rms, 6)}
    except Exception as exc:
        from reflectorcli.studies.batch import _describe_error

        return RunRecord(task.index, task.seed, task.overrides, None, _describe_error(exc), time.perf_counter() - t0)
    return RunRecord(task.index, task.seed, task.overrides, summary, None, time.perf_counter() - t0)


def _effort(summary: Mapping[str, Any]) -> float:
    """Steering effort of a run, degrees of heading-correction change per metre driven (from
    :func:`tune_task`); the RMS heading error when a summary lacks it."""
    control = summary.get("control")
    if isinstance(control, Mapping):
        v = control.get("correction_tv_deg_per_m")
        if isinstance(v, (int, float)) and math.isfinite(v):
            return float(v)
    v = (summary.get("tracking") or {}).get("heading_rms_deg", 0.0)
    return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else 0.0


#: Score weight of the effort term: metres of cross-track RMS worth one degree of correction
#: change per metre driven. A gain that halves a 4 mm error is worth a few deg/m more work;
#: one that buys 0.1 mm with an oscillating command is not.
EFFORT_WEIGHT_M_PER_DEG = 0.002


def _score_records(gains: Gains, records: Sequence[RunRecord], *, effort_weight: float) -> Evaluation:
    xt, p95, mx, hd, pos, eff = [], [], [], [], [], []
    errors = ok = 0
    penalties = 0.0
    for r in records:
        if r.summary is None:
            errors += 1
            penalties += FAIL_PENALTY_M
            continue
        tr = r.summary.get("tracking") or {}
        rms = _f(tr.get("cross_track_rms_m"))
        xt.append(rms if math.isfinite(rms) else FAIL_PENALTY_M)
        p95.append(_f(tr.get("cross_track_p95_m")))
        mx.append(_f(tr.get("cross_track_max_m")))
        hd.append(_f(tr.get("heading_rms_deg")))
        pos.append(_f((r.summary.get("localization") or {}).get("position_rms_m")))
        eff.append(_effort(r.summary))
        if r.ok:
            ok += 1
        else:
            penalties += FAIL_PENALTY_M
    n = len(records)

    def mean(v: list[float]) -> float:
        a = np.array(v, dtype=float)
        a = a[np.isfinite(a)]
        return round(float(a.mean()), 9) + 0.0 if a.size else math.nan

    xt_mean = mean(xt) if xt else FAIL_PENALTY_M
    eff_mean = mean(eff) if eff else 0.0
    score = (sum(xt) + errors * FAIL_PENALTY_M) / max(n, 1) + effort_weight * eff_mean + penalties / max(n, 1)
    finite_mx = [v for v in mx if math.isfinite(v)]
    return Evaluation(gains, n, ok, errors, xt_mean, mean(p95), max(finite_mx) if finite_mx else math.nan,
                      mean(hd), mean(pos), eff_mean, round(float(score), 9) + 0.0)


def _f(v: Any) -> float:
    """A summary figure as a float; NaN for a missing or non-finite one (the summary writes None)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return math.nan
    return float(v)


def evaluate(mission: Any, gains: Gains, *, seeds_base: int, runs: int, executor: Any, first_index: int = 0,
             ranges: Mapping[str, Sequence[Any]] | None = None,
             effort_weight: float = EFFORT_WEIGHT_M_PER_DEG,
             on_record: Callable[[RunRecord], None] | None = None) -> Evaluation | None:
    """Score ``gains`` over ``runs`` seeds ``seeds_base + first_index + i`` with the mission's
    random disturbances; None when interrupted (Ctrl-C) before every run finished."""
    tasks = plan_runs(seeds_base, runs, ranges=ranges, fixed=gains.overrides(), scheme="pid",
                      first_index=first_index)
    res = run_batch(mission, tasks, executor=executor, fn=tune_task, on_record=on_record)
    if res.interrupted:
        return None
    return _score_records(gains, res.records, effort_weight=effort_weight)


def tune(mission: Any, *, executor: Any, seeds: int = 4, check_seeds: int = 4,
         ladders: Mapping[str, Sequence[float]] | None = None, patience: int = 2,
         effort_weight: float = EFFORT_WEIGHT_M_PER_DEG,
         on_record: Callable[[int, str, float, RunRecord], None] | None = None,
         on_step: Callable[[TuneStep], None] | None = None) -> TuneResult:
    """Tune Kp, then Ki, then Kd of ``mission``'s PID (scheme forced to ``pid``).

    Parameters
    ----------
    mission
        A loaded mission (:func:`reflectorcli.sim.load_mission`).
    executor
        Where runs execute (:func:`reflectorcli.studies.executors.make_executor`).
    seeds, check_seeds
        Runs per candidate (seeds ``mission seed + i``) and held-out runs for before/after
        (seeds ``mission seed + CHECK_SEED_OFFSET + i``).
    ladders
        Candidate values per stage (default :data:`LADDERS`), raised in order.
    patience
        A stage stops after this many consecutive candidates that make the score worse.
    on_record, on_step
        Called with ``(evaluation number, stage, value, record)`` per finished run (stage
        ``start`` for the mission's own gains, ``check`` for the held-out runs) and with each
        finished step.

    Returns
    -------
    TuneResult
        With ``interrupted=True`` and the steps done so far when Ctrl-C stopped it.
    """
    if seeds < 1 or check_seeds < 1:
        raise UsageError("tuning needs at least one seed and one held-out seed")
    if patience < 1:
        raise UsageError("patience must be at least 1")
    lad = {k: tuple(float(v) for v in (ladders or LADDERS)[k]) for k in STAGES}
    t0 = time.perf_counter()
    ranges = randomize_spec(mission)
    pid = mission.spec.control.pid
    start = Gains(float(pid.kp), float(pid.ki), float(pid.kd))
    every_value = [start.overrides()] + [Gains(v, v, v).overrides() for k in STAGES for v in lad[k][:1] + lad[k][-1:]]
    check_overrides(mission, ranges, every_value)
    base = int(mission.seed)
    tune_seeds = tuple(base + i for i in range(seeds))
    held_out = tuple(base + CHECK_SEED_OFFSET + i for i in range(check_seeds))
    steps: list[TuneStep] = []
    runs = 0
    evaluations = 0

    def run(gains: Gains, stage: str, value: float, *, check: bool = False) -> Evaluation | None:
        nonlocal runs, evaluations
        number = evaluations
        evaluations += 1
        cb = (lambda rec: on_record(number, stage, value, rec)) if on_record is not None else None
        ev = evaluate(mission, gains, seeds_base=base, runs=check_seeds if check else seeds,
                      first_index=CHECK_SEED_OFFSET if check else 0, executor=executor, ranges=ranges,
                      effort_weight=effort_weight, on_record=cb)
        if ev is not None:
            runs += ev.runs
        return ev

    def result(gains: Gains, before: Evaluation | None, after: Evaluation | None, ref: Evaluation | None,
               interrupted: bool, kept: bool = False) -> TuneResult:
        return TuneResult(start, gains, before, after, ref, tuple(steps), runs, tune_seeds, held_out,
                          interrupted, time.perf_counter() - t0, kept)

    ref = run(start, "start", 0.0)
    if ref is None:
        return result(start, None, None, None, True)
    current = Gains(lad["kp"][0], 0.0, 0.0)
    best: Evaluation | None = None
    for stage in STAGES:
        misses = 0
        for value in lad[stage]:
            cand = current.with_(stage, value)
            if best is not None and cand == best.gains:
                continue
            ev = run(cand, stage, value)
            if ev is None:
                return result(best.gains if best else start, None, None, ref, True)
            better = best is None or ev.score < best.score * (1.0 - MIN_IMPROVEMENT)
            worse = best is not None and ev.score > best.score * (1.0 + MIN_IMPROVEMENT)
            step = TuneStep(stage, value, ev, better)
            steps.append(step)
            if on_step is not None:
                on_step(step)
            if better:
                best, current, misses = ev, cand, 0
            elif worse:
                # raised too far (oscillation, effort): after `patience` worse values in a row
                # the stage is over; values that change nothing let the raising go on
                misses += 1
                if misses >= patience:
                    break
            else:
                misses = 0
    assert best is not None
    kept = not best.score < ref.score
    final = start if kept else best.gains
    before = run(start, "check", 0.0, check=True)
    if before is None:
        return result(final, None, None, ref, True, kept)
    after = before if final == start else run(final, "check", 1.0, check=True)
    if after is None:
        return result(final, before, None, ref, True, kept)
    return result(final, before, after, ref, False, kept)


# ========================================================================= gains back into YAML


def _round_trip() -> Any:
    """ruamel.yaml in round-trip mode: comments, key order, flow or block style, quotes and the
    text of every untouched scalar come back as they were read."""
    from ruamel.yaml import YAML

    rt = YAML(typ="rt")
    rt.preserve_quotes = True
    rt.width = 1 << 16  # never fold a long line of the user's file
    rt.representer.add_representer(float, _float_yaml11)
    return rt


def _float_yaml11(representer: Any, v: float) -> Any:
    """A float as its shortest text, with the dot before an exponent that YAML 1.1 (PyYAML, which
    reads missions) needs to see a float: ``1.0e-07``, where ruamel writes ``1e-07``."""
    text = repr(v)
    if "e" in text and "." not in text:
        text = text.replace("e", ".0e")
    return representer.represent_scalar("tag:yaml.org,2002:float", text)


def _mapping_indent(text: str) -> int | None:
    """Indentation step of the file's first nested block mapping (ruamel's guess only gives the
    block sequences' when there are any); None when it has none."""
    parent: int | None = None
    for line in text.splitlines():
        code = re.sub(r"(^|\s)#.*$", "", line).rstrip()
        if not code:
            continue
        indent = len(code) - len(code.lstrip(" "))
        if parent is not None and indent > parent and not code.lstrip().startswith("- "):
            return indent - parent
        parent = indent if code.endswith(":") and not code.lstrip().startswith("- ") else None
    return None


def _set_in(mapping: Any, entries: Mapping[str, Any]) -> None:
    """Set ``entries`` in a ruamel mapping: existing keys in place, new ones at its end -- before
    the blank and comment lines after its last entry, which ruamel keeps with that entry (so the
    new keys would otherwise land below a comment about the next section)."""
    new = [k for k in entries if k not in mapping]
    last = next(reversed(mapping), None)
    mapping.update(entries)
    slot = mapping.ca.items.get(last) if new and not mapping.fa.flow_style() else None
    if slot and slot[2] is not None:
        token = slot[2]  # "# its own comment\n" (or "\n"), then the lines below
        own, nl, below = token.value.partition("\n")
        if below:
            token.value = own + nl
            moved = copy.copy(token)
            moved.value = "\n" + below
            mapping.ca.items[new[-1]] = [None, None, moved, None]


def _flow(entries: Mapping[str, Any]) -> Any:
    from ruamel.yaml.comments import CommentedMap

    m = CommentedMap(entries)
    m.fa.set_flow_style()
    return m


def gains_yaml(text: str, gains: Gains, *, scheme: str | None = None,
               rebase: tuple[Path, Path] | None = None, file: str = "<mission>") -> str:
    r"""The mission file ``text`` with ``control.pid`` set to ``gains``; every other line kept.

    A ruamel.yaml round trip: comments, key order, styles and the text of every other value are
    kept. ``scheme`` also sets ``control.scheme``; ``rebase=(from_dir, to_dir)`` rewrites relative
    ``map``/``layout`` paths so that they point at the same files from ``to_dir``. Missing keys
    are added at the end of their mapping, in its style (block or flow); a missing ``pid`` as a
    flow mapping.

    >>> print(gains_yaml("name: x  # keep\ncontrol:\n  pid: {kp: 1.0, ki: 0}\n", Gains(2.5, 0.01, 0.0)), end="")
    name: x  # keep
    control:
      pid: {kp: 2.5, ki: 0.01, kd: 0.0}
    """
    import io

    from ruamel.yaml.error import YAMLError
    from ruamel.yaml.comments import CommentedMap
    from ruamel.yaml.util import load_yaml_guess_indent

    rt = _round_trip()
    try:
        # ruamel has one indentation per document: the file's own (block sequences as ruamel
        # guesses them: the item's column and the dash's, from the key's)
        try:
            root, seq_indent, dash_offset = load_yaml_guess_indent(text, yaml=rt)
        except IndexError:  # the guess trips on a bare "-" item line: ruamel's default indents
            root, seq_indent, dash_offset = rt.load(text), None, None
    except YAMLError as exc:
        raise InputError.single(file, f"YAML error: {exc}") from None
    if not isinstance(root, CommentedMap):
        raise InputError.single(file, "mission file must be a mapping")
    mapping_indent = _mapping_indent(text) or 2
    if dash_offset is None:
        rt.indent(mapping=mapping_indent, sequence=mapping_indent + 2, offset=mapping_indent)
    else:
        rt.indent(mapping=mapping_indent, sequence=seq_indent, offset=dash_offset)
    rt.explicit_start = re.match(r"(?:[ \t]*(?:#.*)?\n)*---(?:\s|$)", text) is not None
    values = {"kp": float(gains.kp), "ki": float(gains.ki), "kd": float(gains.kd)}
    control = root.get("control")
    if not isinstance(control, CommentedMap) or not control:
        control = CommentedMap()  # "control:" empty, null or {}: a block mapping in its place
        root["control"] = control
    if scheme is not None:
        _set_in(control, {"scheme": scheme})
    pid = control.get("pid")
    if isinstance(pid, CommentedMap) and pid:
        _set_in(pid, values)  # in place, comments beside them kept; missing ones added at the end
    else:  # "pid:" empty, null or {} (or absent)
        _set_in(control, {"pid": _flow(values)})
    if rebase is not None and rebase[0].resolve() != rebase[1].resolve():
        for key in ("map", "layout"):
            ref_text = root.get(key)
            if not isinstance(ref_text, str) or not ref_text:
                continue
            ref = Path(ref_text)
            if ref.is_absolute():
                continue
            target = (rebase[0].resolve() / ref).resolve()
            to_dir = rebase[1].resolve()
            # relative while the two share more than the root, else absolute (no ../../../x)
            shared = Path(os.path.commonpath([target, to_dir]))
            new = Path(os.path.relpath(target, to_dir) if shared != Path(shared.anchor) else str(target)).as_posix()
            root[key] = type(ref_text)(new)  # a quoted path stays quoted the same way
    out = io.StringIO()
    rt.dump(root, out)
    return out.getvalue()


def write_gains(source: str | os.PathLike[str], target: str | os.PathLike[str], gains: Gains, *,
                scheme: str | None = None) -> None:
    """Copy the mission file ``source`` to ``target`` with ``control.pid`` set to ``gains``.

    Only the gain values change (and ``control.scheme`` when ``scheme`` is given; and ``map`` /
    ``layout`` when the copy lives in another folder, so they still point at the same files):
    comments, order and style of every other line are kept (:func:`gains_yaml`). The copy is
    checked by loading it as a mission before it replaces ``target``.
    """
    src, dst = Path(source), Path(target)
    text = src.read_text(encoding="utf-8")
    dst.parent.mkdir(parents=True, exist_ok=True)
    new_text = gains_yaml(text, gains, scheme=scheme, rebase=(src.parent, dst.parent), file=str(src))
    # check the copy loads as a mission (beside the target, so relative paths resolve) first
    probe = dst.with_name(f".{dst.name}.check.yaml")
    try:
        probe.write_text(new_text, encoding="utf-8")
        from reflectorcli.sim import load_mission

        copy = load_mission(probe)
        pid_spec = copy.spec.control.pid
        if (pid_spec.kp, pid_spec.ki, pid_spec.kd) != (gains.kp, gains.ki, gains.kd):
            raise RuntimeError("the gains written into the mission copy do not read back the same")
    finally:
        try:
            probe.unlink()
        except FileNotFoundError:
            pass
    atomic_write(dst, new_text)
