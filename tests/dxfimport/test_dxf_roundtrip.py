"""``survey --format dxf`` read back by ``import-dxf`` gives the map's obstacles (and roads, marks) back."""

from __future__ import annotations

import pytest
from helpers_dxf import MAPS, run

from reflectorcli.model.topology import load_map


def _shape(poly):
    return poly.normalize().wkt


@pytest.mark.parametrize("name", ["paper-1m", "fine-0.5m", "distribution-centre"])
def test_survey_dxf_round_trip(tmp_path, name):
    original = load_map(MAPS / f"{name}.yaml")
    res = run("survey", MAPS / f"{name}.yaml", "--format", "dxf", "-o", tmp_path)
    assert res.exit_code == 0, res.stderr
    dxf = tmp_path / f"{name}.survey.dxf"
    out = tmp_path / "back.yaml"
    res = run("import-dxf", dxf, "-o", out, "--grid-m", repr(original.lattice.spacing), "--json")
    assert res.exit_code == 0, res.stderr
    assert res.json()["left_out"] == []
    back = load_map(out)
    assert back.name == original.name

    # the same obstacles: ids, kinds and outlines (a polygon that is a rectangle comes back as a rect)
    def obstacles(topo):
        return {o.id: (o.kind, _shape(o.polygon)) for o in topo.obstacles}
    assert obstacles(back) == obstacles(original)
    for a, b in zip(sorted(original.obstacles, key=lambda o: o.id), sorted(back.obstacles, key=lambda o: o.id)):
        assert a.polygon.equals(b.polygon)

    # and the roads, their widths, the reference marks and the named nodes
    assert {r.id: (r.points, r.width) for r in back.roads} == {r.id: (r.points, r.width) for r in original.roads}
    assert {(r.id, r.x, r.y) for r in back.references} == {(r.id, r.x, r.y) for r in original.references}
    named = {(n.id, n.x, n.y) for n in original.nodes if n.id != n.lattice_id}
    assert {(n.id, n.x, n.y) for n in back.nodes if n.id != n.lattice_id} == named

    # the repeats of the map come back as repeats
    text = out.read_text()
    if name == "distribution-centre":
        assert "{id: rack-w, kind: shelf, rect: [1, 1, 59, 2], repeat: {count: 64, step: [0, 3]}}" in text
        assert "{id: UP-W1, at: [1, 1], repeat: {count: 64, step: [0, 3]}}" in text


def test_layout_of_the_round_trip_matches_the_original(tmp_path):
    res = run("survey", MAPS / "paper-1m.yaml", "--format", "dxf", "-o", tmp_path)
    assert res.exit_code == 0
    out = tmp_path / "back.yaml"
    assert run("import-dxf", tmp_path / "paper-1m.survey.dxf", "-o", out, "--grid-m", "1").exit_code == 0
    a = run("layout", MAPS / "paper-1m.yaml", "--json").json()
    b = run("layout", out, "--json").json()
    # the map's omit list and extra reflector are not in the drawing; everything else is the same
    spots_a = {(r["x"], r["y"]) for r in a["reflectors"] if r["side"] != "extra"}
    spots_b = {(r["x"], r["y"]) for r in b["reflectors"]}
    assert spots_a <= spots_b and spots_b - spots_a <= {(12.5, 0.5)}
