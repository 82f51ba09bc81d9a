"""Fuzz: mutated copies of every example file through the commands. Always exit 0, 1 or 2
with a located message; never a traceback or an internal error."""

from __future__ import annotations

import os
import re
import zlib

import pytest
from conftest import MAPS, run_cli
from fuzz_mutations import mutations

LOCATED = re.compile(r"^\S.*:\d+: \S.*: .+")
SMALL_MAPS = [m for m in MAPS if m.stat().st_size < 4000 and "distribution" not in m.name]
N_PER_MAP = int(os.environ.get("FUZZ_CASES", "500"))


def _check(res, path):
    assert res.exit_code in (0, 1, 2), (res.exit_code, res.stderr)
    assert "Traceback" not in res.stderr and "internal error" not in res.stderr, res.stderr
    if res.exit_code == 2:
        first = res.stderr.splitlines()[0]
        assert first.startswith(str(path)) and LOCATED.match(first), res.stderr


@pytest.mark.parametrize("src", SMALL_MAPS, ids=[m.stem for m in SMALL_MAPS])
def test_fuzz_layout(tmp_path, src):
    text = src.read_text()
    path = tmp_path / src.name
    for k, mutated in enumerate(mutations(text, N_PER_MAP, seed=zlib.crc32(src.name.encode()))):
        path.write_text(mutated)
        res = run_cli("layout", path, "--json")
        try:
            _check(res, path)
        except AssertionError:
            print(f"--- case {k}:\n{mutated}")
            raise
