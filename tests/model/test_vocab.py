"""Each choice once: the vocabulary's tuples are its Literals, the schemas take their choices
from it, and no model module spells a choice list of its own."""

from __future__ import annotations

import re
from pathlib import Path
from typing import get_args

import pytest

from reflectorcli.model import vocab
from reflectorcli.model.scheme import SCHEME_NAMES, Scheme

MODEL = Path(vocab.__file__).resolve().parent
PKG = MODEL.parent

PAIRS = [(vocab.Side, vocab.SIDES), (vocab.DropReason, vocab.DROP_REASONS), (vocab.StartCase, vocab.START_CASES),
         (vocab.SchemeName, vocab.SCHEME_NAMES), (vocab.ReflectorType, vocab.REFLECTOR_TYPES),
         (vocab.ObstacleKind, vocab.OBSTACLE_KINDS), (vocab.MountKind, vocab.MOUNT_KINDS),
         (vocab.FixKind, vocab.FIX_KINDS), (vocab.GapReason, vocab.GAP_REASONS)]


@pytest.mark.parametrize("lit,names", PAIRS, ids=[str(n[0]) for _, n in PAIRS])
def test_tuples_are_the_literals(lit, names):
    assert names == get_args(lit) and len(set(names)) == len(names)


def test_scheme_enum_is_the_scheme_names():
    assert tuple(s.value for s in Scheme) == SCHEME_NAMES == vocab.SCHEME_NAMES


def test_auto_scheme_rule():
    assert vocab.scheme_for("auto", vocab.AUTO_LIMIT_SPACING_M) == "limit"
    assert vocab.scheme_for("auto", 0.999) == "pid"
    for name in ("limit", "pid", "none"):
        assert vocab.scheme_for(name, 0.5) == name == vocab.scheme_for(name, 2.0)


def test_no_model_module_spells_a_choice_list():
    """Literal choice lists of strings live in vocab.py only (one-value Literals like a file's
    version number excepted)."""
    offenders = []
    for path in sorted(MODEL.glob("*.py")):
        if path.name == "vocab.py":
            continue
        for k, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if re.search(r"Literal\[\s*\"[^\"]*\"\s*,", line):
                offenders.append(f"{path.name}:{k}: {line.strip()}")
    assert not offenders, "\n".join(offenders)


def test_the_constants_others_import_are_the_vocabulary():
    from reflectorcli.coverage import intervals
    from reflectorcli.model import layout

    assert layout.DROP_REASONS is vocab.DROP_REASONS and layout.START_CASES is vocab.START_CASES
    assert layout.LAYOUT_KIND == vocab.LAYOUT_KIND and layout.LAYOUT_VERSION == vocab.LAYOUT_VERSION
    assert intervals.GAP_REASONS is vocab.GAP_REASONS


def test_the_schema_uses_the_vocabulary_for_every_choice():
    from reflectorcli.model import schema

    assert schema.MissionStartSpec.model_fields["case"].annotation is vocab.StartCase
    assert schema.ControlSpec.model_fields["scheme"].annotation is vocab.SchemeName
    assert schema.LocalizationSpec.model_fields["fix"].annotation is vocab.FixKind
    assert schema.ObstacleSpec.model_fields["kind"].annotation is vocab.ObstacleKind
    assert schema.MountSpec.model_fields["kind"].annotation is vocab.MountKind
    assert schema.LayoutReflectorSpec.model_fields["side"].annotation is vocab.Side
    assert schema.LayoutDroppedSpec.model_fields["reason"].annotation is vocab.DropReason
