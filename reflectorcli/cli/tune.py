"""``reflectorcli tune``: PID gains by the paper's procedure, in the simulator."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from .common import (
    EXIT_INTERRUPT,
    app,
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

__all__ = ["tune_cmd"]


@app.command("tune")
def tune_cmd(
    mission_file: Annotated[Path, typer.Argument(metavar="MISSION", help="Mission file (YAML), e.g. missions/fine-shuttle.yaml.")],
    seeds: Annotated[int, typer.Option("--seeds", min=1, max=1000,
                                       help="Runs per candidate gain (seeds mission seed + i).")] = 4,
    check_seeds: Annotated[int, typer.Option("--check-seeds", min=1, max=1000,
                                             help="Held-out runs comparing the mission's gains with the tuned ones.")] = 4,
    patience: Annotated[int, typer.Option("--patience", min=1, max=20,
                                          help="A stage stops after this many candidates in a row that make the score worse.")] = 2,
    kp_values: Annotated[Optional[str], typer.Option("--kp-values", metavar="A,B,C",
                                                     help="Kp candidates, raised in this order (default: 0.25 … 64).")] = None,
    ki_values: Annotated[Optional[str], typer.Option("--ki-values", metavar="A,B,C",
                                                     help="Ki candidates, from small (default: 0.001 … 2).")] = None,
    kd_values: Annotated[Optional[str], typer.Option("--kd-values", metavar="A,B,C",
                                                     help="Kd candidates, from small (default: 0.5 … 100).")] = None,
    workers: Annotated[Optional[int], typer.Option("--workers", "-w", min=1, max=1024,
                                                   help="Local worker processes (default: all cores; 1 runs in this process).")] = None,
    scheduler: Annotated[Optional[str], typer.Option("--scheduler", metavar="tcp://HOST:PORT",
                                                     help="Run on this dask.distributed scheduler instead of locally.")] = None,
    output: Annotated[Optional[Path], typer.Option("-o", "--output", metavar="OUT.yaml",
                                                   help="Write a copy of the mission with the tuned gains (rest of the file kept).")] = None,
    log: Annotated[Optional[Path], typer.Option("--log", metavar="RUNS.csv",
                                                help="Every tuning run, one CSV row each, written as runs complete.")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of tables.")] = False,
    quiet: Quiet = False,
) -> None:
    """Tune the PID road-centring gains the paper's way: Kp alone first, then a small Ki raised
    slowly, then Kd - each candidate scored over several seeds and the mission's disturbances,
    with a control-effort term - and compare the mission's gains with the tuned ones on held-out
    seeds. Ctrl-C keeps the finished runs in --log and exits 130.

    Example:

        reflectorcli tune missions/tune-poor-gains.yaml -o out/tuned.yaml
    """
    with handled():
        from reflectorcli.studies.batch import RunCsv, randomize_spec
        from reflectorcli.studies.executors import PoolExecutor, make_executor
        from reflectorcli.studies.tuning import tune as run_tune
        from reflectorcli.studies.tuning import write_gains

        from ..errors import UsageError
        from ..sim import load_mission, resolve_scheme

        check_writable(output, "tuned mission")
        check_writable(log, "run log")
        refuse_clobber([("tuned mission", output), ("run log", log)], [mission_file], final=False)
        from reflectorcli.studies.tuning import LADDERS

        ladders = dict(LADDERS)
        for stage, text in (("kp", kp_values), ("ki", ki_values), ("kd", kd_values)):
            values = parse_levels(text, option=f"--{stage}-values")
            if values is not None:
                if any(v < 0 for v in values):
                    raise UsageError(f"--{stage}-values must not be negative")
                ladders[stage] = tuple(values)
        mission = load_mission(mission_file)
        warn_issues(mission.warnings)
        note_first_compile()
        refuse_clobber([("tuned mission", output), ("run log", log)], list(mission.input_files))
        ranges = randomize_spec(mission)
        executor = make_executor(workers, scheduler)
        runs_log = None
        with executor:
            if isinstance(executor, PoolExecutor):
                executor.start(mission)
            runs_log = (RunCsv(log, sorted({"control.pid.kp", "control.pid.ki", "control.pid.kd", *ranges}),
                               extra_columns=("evaluation", "stage", "value")) if log is not None else None)
            done = 0

            def on_record(number: int, stage: str, value: float, rec: Any) -> None:
                nonlocal done
                done += 1
                if runs_log is not None:
                    runs_log.add(rec, {"evaluation": number, "stage": stage, "value": value}, key=(number,))
                advance()
                if rec.failed:
                    err.print(f"[yellow]run seed {rec.seed} ({stage} {value:g}) raised:[/] {rec.error}",
                              markup=True, highlight=False)

            # the bar counts runs; the total is an upper bound (stages stop early)
            bound = seeds * (1 + sum(len(v) for v in ladders.values())) + 2 * check_seeds
            try:
                with progress_bar(bound, f"tuning {mission.name}") as advance:
                    result = run_tune(mission, executor=executor, seeds=seeds, check_seeds=check_seeds,
                                      patience=patience, ladders=ladders, on_record=on_record)
            finally:
                if runs_log is not None:
                    runs_log.finish()
        data = result.to_json()
        data["mission"] = mission.name
        scheme_now = resolve_scheme(mission, None)
        scheme_set = scheme_now != "pid"
        data["scheme_set"] = scheme_set
        wrote = False
        if output is not None and not result.interrupted:
            write_gains(mission_file, output, result.gains, scheme="pid" if scheme_set else None)
            wrote = True
        if json_out:
            emit_json(data)
        else:
            from ..report.batch_report import tune_summary

            out.print(tune_summary(data, mission=mission.name))
            if scheme_set:
                out.print(f"note: the mission uses the {scheme_now} scheme; the tuned copy sets control.scheme: pid")
            if wrote:
                out.print(f"wrote tuned mission {output}")
            if log is not None:
                out.print(f"wrote run log {log}")
        if result.interrupted:
            err.print(f"interrupted after {len(result.steps)} steps ({result.runs} runs)"
                      + (f", runs kept in {log}" if log else "") + "; no tuned mission written", highlight=False)
            raise typer.Exit(EXIT_INTERRUPT)
