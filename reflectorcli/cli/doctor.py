"""``reflectorcli doctor``: is this installation complete, and do the examples load?"""

from __future__ import annotations

import importlib
import platform
import shutil
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from ..errors import InputError
from .common import EXIT_FAIL, app, emit_json, handled, out

#: (distribution, import name) of what every command needs.
REQUIRED = [
    ("typer", "typer"), ("rich", "rich"), ("PyYAML", "yaml"), ("numpy", "numpy"), ("scipy", "scipy"),
    ("shapely", "shapely"), ("pydantic", "pydantic"), ("matplotlib", "matplotlib"), ("ezdxf", "ezdxf"),
    ("rosbags", "rosbags"), ("msgspec", "msgspec"), ("ruamel.yaml", "ruamel.yaml"), ("numba", "numba"),
]
#: Optional parts: (name, what it enables, probe).
CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


@dataclass
class Check:
    name: str
    ok: bool
    detail: str
    required: bool = True


@dataclass
class Report:
    version: str
    python: str
    platform: str
    dependencies: list[Check] = field(default_factory=list)
    optional: list[Check] = field(default_factory=list)
    examples: list[Check] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.dependencies + self.examples)

    def to_json(self) -> dict[str, Any]:
        d = {"ok": self.ok, "version": self.version, "python": self.python, "platform": self.platform}
        for key in ("dependencies", "optional", "examples"):
            d[key] = [asdict(c) for c in getattr(self, key)]
        return d


def _dependency(dist: str, module: str) -> Check:
    from importlib.metadata import PackageNotFoundError, version

    try:
        v = version(dist)
    except PackageNotFoundError:
        return Check(dist, False, "not installed (pip install -e . in the project's .venv)")
    try:
        importlib.import_module(module)
    except Exception as exc:  # a broken install must be reported, whatever it raises
        return Check(dist, False, f"{v}, but 'import {module}' fails: {type(exc).__name__}: {exc}")
    return Check(dist, True, v)


def _optional() -> list[Check]:
    checks = []
    try:
        import dask
        import distributed

        checks.append(Check("dask.distributed", True,
                            f"dask {getattr(dask, '__version__', '?')}, "
                            f"distributed {getattr(distributed, '__version__', '?')}: "
                            "batch --scheduler tcp://HOST:PORT available", required=False))
    except Exception as exc:
        checks.append(Check("dask.distributed", False,
                            f"not importable ({type(exc).__name__}): batch runs on the local process pool only",
                            required=False))
    browser = next((p for p in map(shutil.which, CHROMIUM_NAMES) if p), None)
    checks.append(Check("chromium", browser is not None,
                        f"{browser}: survey HTML sheets can be rendered to PDF in the tests" if browser else
                        "not found: HTML survey sheets are still written; rendering them to PDF in the tests "
                        "is skipped (Debian: apt-get install chromium)", required=False))
    return checks


def _example_dirs(root: Path | None) -> tuple[Path, Path] | None:
    candidates = [root] if root is not None else [Path.cwd(), Path(__file__).resolve().parents[2]]
    for base in candidates:
        if (base / "maps").is_dir():
            return base / "maps", base / "missions"
    return None


def _examples(root: Path | None) -> list[Check]:
    dirs = _example_dirs(root)
    if dirs is None:
        where = root if root is not None else "the current directory or the source tree"
        return [Check("examples", False, f"no maps/ folder in {where}; give --examples DIR")]
    maps_dir, missions_dir = dirs
    from reflectorcli.model.topology import load_map
    from reflectorcli.planning.placement import generate_layout

    checks = []
    for path in sorted(maps_dir.glob("*.yaml")):
        t0 = time.perf_counter()
        try:
            lay = generate_layout(load_map(path))
        except InputError as exc:
            checks.append(Check(str(path), False, str(exc).splitlines()[0]))
            continue
        checks.append(Check(str(path), True, f"{len(lay.ids)} reflectors, {len(lay.calibration_nodes)} "
                                             f"calibration nodes ({time.perf_counter() - t0:.2f} s)"))
    missions = sorted(missions_dir.glob("*.yaml")) if missions_dir.is_dir() else []
    if missions:
        load_mission: Any = None
        try:
            from ..sim import load_mission
        except ImportError:
            pass
        for path in missions:
            if load_mission is None:
                checks.append(Check(str(path), False, "the simulator (reflectorcli.sim) is not available"))
                continue
            try:
                load_mission(path)
            except InputError as exc:
                checks.append(Check(str(path), False, str(exc).splitlines()[0]))
                continue
            checks.append(Check(str(path), True, "mission loads: map, layout, start and goals valid"))
    return checks


def _short(name: str) -> str:
    try:
        return str(Path(name).relative_to(Path.cwd()))
    except ValueError:
        return name


def diagnose(root: Path | None = None) -> Report:
    """Collect versions, optional parts and example checks (no printing)."""
    from .. import __version__

    rep = Report(__version__, sys.version.split()[0], platform.platform())
    rep.dependencies = [_dependency(d, m) for d, m in REQUIRED]
    for c in rep.dependencies:
        if c.name == "numba" and c.ok:  # the simulator's compiled kernels: cached, or compiled on first use
            from reflectorcli.sim.truth.lidar_kernel import kernels_cached

            c.detail += ("; the simulator's kernels are compiled and cached" if kernels_cached() else
                         "; the simulator's kernels are not compiled yet: the first run compiles them (10–20 s)")
    rep.optional = _optional()
    rep.examples = _examples(root)
    return rep


@app.command("doctor")
def doctor_cmd(
    examples: Annotated[Optional[Path], typer.Option(
        "--examples", metavar="DIR",
        help="Folder holding maps/ and missions/ to try (default: the current directory, else the source tree).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of tables.")] = False,
) -> None:
    """Check the installation: versions of reflectorcli and its dependencies, optional parts (Dask,
    Chromium) and whether every example map and mission loads. Exit 1 when something is broken.

    Example:

        reflectorcli doctor
    """
    with handled():
        rep = diagnose(examples)
        if json_out:
            emit_json(rep.to_json())
        else:
            from rich.table import Table

            out.print(f"[bold]reflectorcli {rep.version}[/] on Python {rep.python} ({rep.platform})")
            table = Table(show_header=False, box=None, pad_edge=False)
            table.add_column(width=2)
            table.add_column(no_wrap=True)
            table.add_column()
            for title, rows in (("dependencies", rep.dependencies), ("optional", rep.optional),
                                ("examples", rep.examples)):
                table.add_row("", f"[bold]{title}[/]", "")
                for c in rows:
                    mark = "[green]ok[/]" if c.ok else ("[red]!![/]" if c.required else "[yellow]--[/]")
                    table.add_row(mark, _short(c.name), c.detail)
            out.print(table)
            out.print("[green]all good[/]" if rep.ok else "[red]something is broken: see the lines marked !![/]")
        if not rep.ok:
            raise typer.Exit(EXIT_FAIL)
