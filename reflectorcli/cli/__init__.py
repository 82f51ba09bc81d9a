"""The ``reflectorcli`` command line (typer). Each command lives in a module of its own here.

A process imports only the module of the command it runs (:func:`main`); ``--help``, an unknown
command and ``from reflectorcli.cli import app`` (tests) register them all.
"""

from __future__ import annotations

import importlib
import sys
from typing import Annotated, Any, Optional

import typer

from . import common as _common

__all__ = ["app", "main", "COMMANDS"]

#: The commands, in the order `--help` lists them (the order of the work: drawing, layout, proof,
#: simulation, real data, installation, studies). Module ``cli/<name>.py`` registers the command
#: ``<name>`` with ``-`` for ``_``.
COMMANDS = ("import_dxf", "import_graph", "layout", "check", "optimize", "run", "locate", "map_reflectors", "scan", "survey", "tune", "batch", "export", "doctor")


def _register(names: tuple[str, ...] | list[str]) -> typer.Typer:
    """Import the command modules ``names`` (each registers itself on the app), in --help order."""
    for name in names:
        importlib.import_module(f"{__name__}.{name}")
    app = _common.app
    app.registered_commands.sort(key=lambda c: COMMANDS.index(c.callback.__module__.rsplit(".", 1)[-1])
                                 if c.callback is not None else len(COMMANDS))
    return app


def __getattr__(name: str) -> Any:
    if name == "app":
        return _register(COMMANDS)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _version(value: bool) -> None:
    if value:
        from .. import __version__

        typer.echo(f"reflectorcli {__version__}")
        raise typer.Exit()


@_common.app.callback()
def _root(
    version: Annotated[Optional[bool], typer.Option("--version", callback=_version, is_eager=True,
                                                    help="Show the version and exit.")] = None,
) -> None:
    """Plan, check and dry-run reflector-based laser navigation for warehouse AGVs."""


def main() -> None:
    # the root takes flags only (--version, -h/--help), so the first other word names the command
    word = next((a for a in sys.argv[1:] if not a.startswith("-")), None)
    module = None if word is None else word.replace("-", "_")
    _register([module] if module in COMMANDS else list(COMMANDS))()
