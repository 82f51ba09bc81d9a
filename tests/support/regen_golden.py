"""Golden outputs of the example commands: ``--json`` objects and terminal summaries.

The cases run in-process from the repository root, with wall-clock fields taken out (they are
the only ones allowed to change from run to run). ``tests/cli/test_golden_outputs.py`` compares
the commands' outputs with the files in ``tests/golden/commands/``; when a change of output is
meant (a new JSON field, a new line in a summary), regenerate them on purpose and review the diff:

    PYTHONPATH=. python tests/support/regen_golden.py          # rewrite the golden files
    PYTHONPATH=. python tests/support/regen_golden.py --check  # compare only (exit 1 on a difference)
    PYTHONPATH=. python tests/support/regen_golden.py run-pick-run.json   # some cases only
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "tests" / "golden" / "commands"

MAPS = ("paper-1m", "fine-0.5m", "front-270", "nav350-aisles", "distribution-centre")
MISSIONS = ("pick-run", "fine-shuttle", "dc-dock-to-pick", "tune-poor-gains")


def cases() -> dict[str, list[str]]:
    """Golden file name -> the command's arguments (paths relative to the repository root)."""
    out: dict[str, list[str]] = {}
    for m in MAPS:
        out[f"layout-{m}.json"] = ["layout", f"maps/{m}.yaml", "--json"]
        out[f"layout-{m}.txt"] = ["layout", f"maps/{m}.yaml"]
        out[f"check-{m}.json"] = ["check", f"maps/{m}.yaml", "--json"]
        out[f"check-{m}.txt"] = ["check", f"maps/{m}.yaml"]
    for m in MISSIONS:
        out[f"run-{m}.json"] = ["run", f"missions/{m}.yaml", "--json"]
        out[f"run-{m}.txt"] = ["run", f"missions/{m}.yaml"]
    out["optimize-paper-1m.json"] = ["optimize", "maps/paper-1m.yaml", "--json"]
    out["optimize-paper-1m.txt"] = ["optimize", "maps/paper-1m.yaml"]
    return out


#: JSON keys that hold wall-clock time
WALL_KEYS = re.compile(r"wall|real_time")
#: the same in terminal summaries: "(5.43 s wall)" after a run, "· 0.29 s" ending a header
#: (either may be wrapped onto the next line)
WALL_RUN = re.compile(r"\d+(\.\d+)?(?=\s+s\s+wall\))")
WALL_END = re.compile(r"(·\s+)\d+(\.\d+)?(\s+s)(?=\s*\n|\s*$)")


def same(golden: str, actual: str) -> bool:
    """Golden and actual text alike up to the placement of line breaks and spaces (a summary
    paragraph wraps where its wall time's digits put it)."""
    return golden.split() == actual.split()


def _scrub_json(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _scrub_json(v) for k, v in obj.items() if not WALL_KEYS.search(str(k))}
    if isinstance(obj, list):
        return [_scrub_json(v) for v in obj]
    return obj


def scrub(name: str, text: str) -> str:
    """The output with wall-clock values taken out."""
    if name.endswith(".json"):
        return json.dumps(_scrub_json(json.loads(text)), indent=1, ensure_ascii=False) + "\n"
    return WALL_END.sub(r"\1<wall>\3", WALL_RUN.sub("<wall>", text))


@contextmanager
def _at_root() -> Iterator[None]:
    old = os.getcwd()
    os.chdir(ROOT)
    try:
        yield
    finally:
        os.chdir(old)


def output_of(args: list[str]) -> tuple[int, str]:
    """Exit code and stdout of ``reflectorcli ARGS``, run in-process at the repository root."""
    from typer.testing import CliRunner

    from reflectorcli.cli import app

    with _at_root():
        res = CliRunner().invoke(app, args, catch_exceptions=False)
    return res.exit_code, res.stdout


#: a JSON output larger than this is kept as its digest and an outline (a 16,000-reflector
#: layout would be a 3.5 MB golden file); the outline shows what changed, the digest that it did
MAX_INLINE_BYTES = 200_000


def _outline(obj: Any) -> Any:
    """Scalars as they are, lists as their length and first item, mappings by key."""
    if isinstance(obj, dict):
        return {k: _outline(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return {"items": len(obj), "first": _outline(obj[0]) if obj else None}
    return obj


def render(name: str, args: list[str]) -> str:
    """The golden file's text: the command line, its exit code and its scrubbed output."""
    code, stdout = output_of(args)
    body = scrub(name, stdout)
    if name.endswith(".json"):
        data = json.loads(body)
        head: dict[str, Any] = {"argv": args, "exit": code}
        if len(body) > MAX_INLINE_BYTES:
            head |= {"sha256": hashlib.sha256(body.encode()).hexdigest(), "outline": _outline(data)}
        else:
            head["stdout"] = data
        return json.dumps(head, indent=1, ensure_ascii=False) + "\n"
    return f"$ reflectorcli {' '.join(args)}\n# exit {code}\n{body}"


def main(argv: list[str]) -> int:
    check = "--check" in argv
    wanted = [a for a in argv if not a.startswith("--")]
    all_cases = cases()
    unknown = [w for w in wanted if w not in all_cases]
    if unknown:
        print(f"unknown cases: {', '.join(unknown)}; known: {', '.join(all_cases)}", file=sys.stderr)
        return 2
    GOLDEN.mkdir(parents=True, exist_ok=True)
    differ = []
    for name, args in all_cases.items():
        if wanted and name not in wanted:
            continue
        text = render(name, args)
        path = GOLDEN / name
        if check:
            if not path.is_file() or not same(path.read_text(encoding="utf-8"), text):
                differ.append(name)
        else:
            tmp = path.with_suffix(path.suffix + ".tmp")
            tmp.write_text(text, encoding="utf-8")
            tmp.replace(path)
            print(f"wrote {path.relative_to(ROOT)}")
    if differ:
        print("differ: " + ", ".join(differ), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
