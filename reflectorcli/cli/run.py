"""``reflectorcli run``: one mission in the simulator."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from reflectorcli.model.scheme import Scheme

from .common import (
    EXIT_FAIL,
    app,
    check_plot,
    check_writable,
    emit_json,
    handled,
    note_first_compile,
    out,
    refuse_clobber,
    warn_issues,
)
from .progress import Quiet


@app.command("run")
def run_cmd(
    mission_file: Annotated[Path, typer.Argument(metavar="MISSION", help="Mission file (YAML), e.g. missions/pick-run.yaml.")],
    seed: Annotated[Optional[int], typer.Option("--seed", min=0, help="Random seed (default: the mission's seed).")] = None,
    scheme: Annotated[Optional[Scheme], typer.Option(
        "--scheme", help="Road-centring scheme (none: heading hold only). Overrides the mission's "
                         "control.scheme.")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of tables.")] = False,
    trace: Annotated[Optional[Path], typer.Option("--trace", metavar="F.csv",
                                                  help="Write the per-step trace: truth, estimate, offset, command, events.")] = None,
    plot: Annotated[Optional[Path], typer.Option("--plot", metavar="F.svg|png",
                                                 help="Draw the route on the map and the offset along the route.")] = None,
    bag: Annotated[Optional[Path], typer.Option("--bag", metavar="DIR",
                                                help="Write the run as a ROS bag: /scan (rendered beam by beam from the "
                                                     "world), /odom, /imu, /ground_truth, /tf.")] = None,
    bag_format: Annotated[Optional[str], typer.Option("--bag-format", metavar="ros2|ros1",
                                            help="ros2: DIR is the bag directory; ros1: a .bag file "
                                                 "(default: ros1 when --bag ends in .bag, else ros2).")] = None,
    bag_storage: Annotated[str, typer.Option("--bag-storage", metavar="sqlite3|mcap",
                                             help="Storage of a ROS 2 bag.")] = "sqlite3",
    quiet: Quiet = False,
    bag_ros_distro: Annotated[str, typer.Option(
        "--bag-ros-distro", metavar="humble|iron|jazzy|kilted|rolling",
        help="ROS 2 distribution that reads the bag: humble, iron, jazzy write rosbag2 metadata version 8 "
             "(QoS as a YAML string), kilted and rolling version 9.")] = "humble",
) -> None:
    """Dry-run a mission the way the paper's AGV drives it: calibration on the start node, dead
    reckoning with lidar fixes, mismatch handling, and the limit or PID road-centring correction.
    Exit 0 when every goal is reached on the road, 1 otherwise.

    Example:

        reflectorcli run missions/pick-run.yaml --scheme pid --plot out/pick-run.svg
    """
    with handled():
        from ..sim import load_mission, simulate

        from ..errors import UsageError
        from ..io.bagwriter import FORMATS, STORAGES, bag_target, check_target

        if bag_format is None:
            bag_format = "ros1" if bag is not None and bag.suffix == ".bag" else "ros2"
        if bag_format not in FORMATS or bag_storage not in STORAGES:
            raise UsageError(f"unknown --bag-format '{bag_format}' or --bag-storage '{bag_storage}'",
                             hint="--bag-format ros2|ros1, --bag-storage sqlite3|mcap")
        bag_out = bag_target(bag, bag_format) if bag is not None else None
        check_writable(trace, "trace")
        check_plot(plot)
        check_writable(bag_out, "bag", "ros1 bag" if bag_format == "ros1" else None, folder=bag_format == "ros2")
        if bag_out is not None:
            check_target(bag_out, bag_format)
        outputs = [("trace", trace), ("plot", plot), ("bag", bag_out)]
        refuse_clobber(outputs, [mission_file], final=False)
        mission = load_mission(mission_file)
        warn_issues(mission.warnings)
        refuse_clobber(outputs, list(mission.input_files))
        note_first_compile()
        if bag is not None:  # the run as a ROS bag (sim.recording, io.bagwriter)
            from ..io.bagwriter import ROS_DISTROS
            from ..sim.recording import record_run
            from .progress import StageProgress

            if bag_ros_distro not in ROS_DISTROS:
                raise UsageError(f"unknown --bag-ros-distro '{bag_ros_distro}'", hint=f"use one of {', '.join(ROS_DISTROS)}")
            with StageProgress("bag") as stage:
                result, bag_path = record_run(mission, bag, fmt=bag_format, storage=bag_storage, ros_distro=bag_ros_distro, seed=seed, scheme=None if scheme is None else scheme.value,
                                              record_trace=trace is not None or plot is not None,
                                              progress=lambda k, n: stage("writing", k / max(n, 1)))
        else:
            result = simulate(mission, seed=seed, scheme=None if scheme is None else scheme.value, record_trace=trace is not None or plot is not None)
        if trace is not None:
            from ..report.run_report import write_trace

            write_trace(result, trace)
        if plot is not None:
            from ..report.run_report import plot_run

            plot_run(mission, result, plot)
        if json_out:
            emit_json(result.summary())
        else:
            from ..report.run_report import run_summary

            out.print(run_summary(mission, result))
            for path, what in ((trace, "trace"), (plot, "drawing"), (bag_path if bag is not None else None, "bag")):
                if path is not None:
                    out.print(f"wrote {what} {path}")
        if not result.ok:
            raise typer.Exit(EXIT_FAIL)
