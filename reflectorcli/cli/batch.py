"""``reflectorcli batch``: Monte Carlo runs of one mission, locally or on a Dask cluster."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from reflectorcli.model.scheme import Scheme
from reflectorcli.studies.sweeps import StudyName

from .common import (
    EXIT_FAIL,
    EXIT_INTERRUPT,
    EXIT_OK,
    app,
    check_plot,
    check_writable,
    emit_json,
    err,
    handled,
    note_first_compile,
    out,
    parse_levels,
    refuse_clobber,
    warn_issues,
)
from .progress import Quiet, progress_bar

__all__ = ["batch_cmd"]


@app.command("batch")
def batch_cmd(
    mission_file: Annotated[Path, typer.Argument(metavar="MISSION", help="Mission file (YAML), e.g. missions/pick-run.yaml.")],
    runs: Annotated[int, typer.Option("--runs", "-n", min=1, max=1_000_000,
                                      help="Runs; run i uses seed (mission seed + i). With --study: runs per level.")] = 20,
    workers: Annotated[Optional[int], typer.Option("--workers", "-w", min=1, max=1024,
                                                   help="Local worker processes (default: all cores; 1 runs in this process).")] = None,
    scheduler: Annotated[Optional[str], typer.Option("--scheduler", metavar="tcp://HOST:PORT",
                                                     help="Run on this dask.distributed scheduler instead of locally.")] = None,
    seed: Annotated[Optional[int], typer.Option("--seed", min=0, help="Base seed instead of the mission's.")] = None,
    scheme: Annotated[Optional[Scheme], typer.Option(
        "--scheme", help="Road-centring scheme, limit or pid (default: the mission's).")] = None,
    study: Annotated[Optional[StudyName], typer.Option(
        "--study", help="Sweep one disturbance over levels and report success and errors per level.")] = None,
    levels: Annotated[Optional[str], typer.Option("--levels", metavar="A,B,C",
                                                  help="Levels of the --study sweep (default: the study's own).")] = None,
    output: Annotated[Optional[Path], typer.Option("-o", "--output", metavar="RUNS.csv",
                                                   help="Per-run CSV, rows written as runs complete.")] = None,
    plot: Annotated[Optional[Path], typer.Option("--plot", metavar="FILE.svg|png",
                                                 help="Histogram of the errors (with --study: errors against the level).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of tables.")] = False,
    quiet: Quiet = False,
) -> None:
    """Run a mission many times with seeds mission seed + i and the random disturbances its
    batch.randomize section declares; report success rate, cross-track and position error
    percentiles and mismatch events. Exit 1 when a run fails (with --study: when a run raises);
    Ctrl-C keeps the finished runs and exits 130.

    Example:

        reflectorcli batch missions/pick-run.yaml --runs 50 -o out/runs.csv --plot out/runs.svg
    """
    with handled():
        from reflectorcli.studies.batch import (
            RunCsv,
            check_overrides,
            plan_runs,
            randomize_spec,
            run_batch,
        )
        from reflectorcli.studies.executors import PoolExecutor, make_executor
        from reflectorcli.studies.statistics import aggregate
        from reflectorcli.studies.sweeps import study_level_sets, study_levels

        from ..errors import UsageError
        from ..sim import load_mission

        if scheme is not None and scheme not in (Scheme.LIMIT, Scheme.PID):
            raise UsageError(f"batch runs the limit or pid scheme, not '{scheme.value}'", hint="use limit or pid")
        check_writable(output, "run table")
        check_plot(plot)
        chosen = study_levels(study.value, parse_levels(levels)) if study is not None else None
        if levels is not None and study is None:
            raise UsageError("--levels needs --study")
        refuse_clobber([("run table", output), ("plot", plot)], [mission_file], final=False)
        mission = load_mission(mission_file)
        warn_issues(mission.warnings)
        note_first_compile()
        refuse_clobber([("run table", output), ("plot", plot)], list(mission.input_files))
        ranges = randomize_spec(mission)
        base = mission.seed if seed is None else seed
        level_sets: list[dict[str, Any]] = [{}]
        note = None
        if chosen is not None:
            the_study, values = chosen
            level_sets, note = study_level_sets(mission, the_study, values)
        check_overrides(mission, ranges, level_sets)
        draws = dict(ranges)
        if chosen is not None and chosen[0].name == "faults":  # each run draws where its slip happens
            from reflectorcli.studies.faults import fault_level_sets

            _sets, extra, _note = fault_level_sets(mission, chosen[1])
            check_overrides(mission, None, [{**fx, p: v} for fx in level_sets for p, r in extra.items() for v in r])
            draws.update(extra)
        tasks = [t for fixed in level_sets for t in plan_runs(base, runs, ranges=draws, fixed=fixed,
                                                                   scheme=None if scheme is None else scheme.value)]
        over_paths = sorted(set(draws) | {p for f in level_sets for p, v in f.items() if isinstance(v, (int, float))})
        executor = make_executor(workers, scheduler)
        log = None
        with executor:
            if isinstance(executor, PoolExecutor):
                executor.start(mission)  # fork the workers before the progress bar's thread exists
            log = RunCsv(output, over_paths) if output is not None else None

            def on_record(rec: Any) -> None:
                if log is not None:
                    lv = _level_index(rec, level_sets)
                    log.add(rec, key=(lv,))
                advance()
                if rec.failed:
                    err.print(f"[yellow]run {rec.index} (seed {rec.seed}) raised:[/] {rec.error}", markup=True,
                              highlight=False)

            what = f"{mission.name}: {len(tasks)} runs" + (f", study {study.value}" if study else "")
            try:
                with progress_bar(len(tasks), what) as advance:
                    result = run_batch(mission, tasks, executor=executor, on_record=on_record)
            finally:
                if log is not None:
                    log.finish()
        stats = result.stats()
        stats["mission"] = mission.name
        stats["executor"] = result.executor
        stats["workers"] = result.workers
        study_obj = None
        if chosen is not None:
            the_study, values = chosen
            per_level = []
            for k, v in enumerate(values):
                recs = [r for r in result.records if _level_index(r, level_sets) == k]
                scheme_of = level_sets[k].get("control.scheme")  # the grid study sweeps both schemes
                extra_f: dict[str, Any] = {}
                if the_study.name == "faults":
                    from reflectorcli.studies.faults import fault_rates

                    extra_f = {"faults": fault_rates(recs)}
                per_level.append({"level": v, **({"scheme": scheme_of} if scheme_of else {}),
                                  **aggregate(recs, planned=runs), **extra_f})
            study_obj = {"study": the_study.name, "parameter": the_study.path, "label": the_study.label,
                         "note": note, "levels": per_level}
            stats["study"] = study_obj
        if plot is not None and result.records:
            from ..report.batch_report import plot_batch, plot_study

            if study_obj is not None:
                plot_study(study_obj, plot, title=f"{mission.name}: study '{study_obj['study']}', {runs} runs per level")
            else:
                plot_batch(result.records, plot, title=f"{mission.name}: {len(result.records)} runs")
        if json_out:
            emit_json(stats)
        else:
            from ..report.batch_report import batch_summary, study_summary

            out.print(batch_summary(stats, mission=mission.name, executor=result.executor, workers=result.workers))
            if study_obj is not None:
                out.print(study_summary(study_obj, mission=mission.name))
                if note:
                    out.print(f"note: {note}")
            for path, what_ in ((output, "run table"), (plot, "plot")):
                if path is not None and (path != plot or result.records):
                    out.print(f"wrote {what_} {path}")
        if result.interrupted:
            err.print(f"interrupted: {len(result.records)} of {len(tasks)} runs finished"
                      + (f", kept in {output}" if output else ""), highlight=False)
            raise typer.Exit(EXIT_INTERRUPT)
        if study_obj is not None:
            raise typer.Exit(EXIT_FAIL if stats["errors"] else EXIT_OK)
        raise typer.Exit(EXIT_OK if stats["failed"] == 0 else EXIT_FAIL)


def _level_index(rec: Any, level_sets: list[dict[str, Any]]) -> int:
    """Which level set a record belongs to (by its overrides)."""
    if len(level_sets) == 1:
        return 0
    over = dict(rec.overrides)
    for k, fixed in enumerate(level_sets):
        if all(over.get(p) == v for p, v in fixed.items()):
            return k
    return -1
