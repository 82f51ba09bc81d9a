"""Deterministic mutations of example files, for the fuzz tests (no hypothesis database needed)."""

from __future__ import annotations

import random
import re
from collections.abc import Iterator

WRONG_VALUES = ["x", "-1", "0", "-0.0", ".nan", ".inf", "-.inf", "1e308", "-1e308", "1e-300", "[]", "{}",
                "null", "true", "[1, 2, 3]", "[[0, 0]]", "'0'", "99999999999999999999", "[.nan, 0]", "~"]
_SCALAR = re.compile(r"(?P<pre>:\s*|-\s+|\[\s*|,\s*)(?P<val>-?\d+(?:\.\d+)?(?:e-?\d+)?|[A-Za-z_][\w.\-]*)")


def mutate(text: str, rng: random.Random) -> str:
    """One random edit of the kind a hand-written YAML file suffers."""
    lines = text.splitlines()
    if not lines:
        return text
    kind = rng.randrange(9)
    i = rng.randrange(len(lines))
    if kind == 0:  # delete a line
        del lines[i]
    elif kind == 1:  # duplicate a line
        lines.insert(i, lines[i])
    elif kind == 2:  # break indentation
        lines[i] = (" " * rng.choice([1, 2, 3])) + lines[i] if rng.random() < 0.5 else lines[i].lstrip()
    elif kind == 3:  # truncate the file
        cut = rng.randrange(len(text) + 1)
        return text[:cut]
    elif kind == 4:  # swap two lines
        j = rng.randrange(len(lines))
        lines[i], lines[j] = lines[j], lines[i]
    else:  # replace a scalar value by a wrong one, or swap two values
        matches = [(k, m) for k, ln in enumerate(lines) for m in _SCALAR.finditer(ln)]
        if not matches:
            return "\n".join(lines)
        k, m = rng.choice(matches)
        if kind == 8 and len(matches) > 1:
            k2, m2 = rng.choice(matches)
            new = m2.group("val")
        else:
            new = rng.choice(WRONG_VALUES)
        ln = lines[k]
        lines[k] = ln[: m.start("val")] + new + ln[m.end("val"):]
    return "\n".join(lines) + "\n"


def mutations(text: str, n: int, seed: int) -> Iterator[str]:
    rng = random.Random(seed)
    for _ in range(n):
        out = text
        for _ in range(rng.choice([1, 1, 1, 2, 3])):
            out = mutate(out, rng)
        yield out
