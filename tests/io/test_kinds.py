"""io.kinds: each input kind told from its first bytes; nothing is refused that is not sure."""

from __future__ import annotations

import pytest
from helpers_cli import ROOT

from reflectorcli.errors import InputError
from reflectorcli.io.kinds import KINDS, refuse_other_kind, sniff


@pytest.fixture
def files(tmp_path):
    made = {
        "scans": ('{\n  "scans": [{"prior": null, "detections": []}]}\n'),
        "lidar-csv": "# a log\nangle_deg,range_m,intensity,frame\n0,1,2,0\n",
        "measured": "id;x;y;z\nR1;0;0;0\n",
        "layout": "# layout\nkind: reflectorcli/layout\nversion: 1\nmap_name: x\n",
        "unknown": "name: something else\nvalue: 3\n",
    }
    out = {}
    for kind, text in made.items():
        p = tmp_path / f"{kind}.txt"
        p.write_text(text, encoding="utf-8")
        out[kind] = p
    bag = tmp_path / "ros2bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    out["bag"] = bag
    ros1 = tmp_path / "a.bag"
    ros1.write_bytes(b"#ROSBAG V2.0\n\x00\x00")
    out["ros1"] = ros1
    return out


def test_sniff_tells_every_kind(files):
    assert sniff(ROOT / "maps" / "paper-1m.yaml") == "map"
    assert sniff(ROOT / "missions" / "pick-run.yaml") == "mission"
    assert sniff(ROOT / "maps" / "small-warehouse.dxf") == "dxf"
    assert {k: sniff(p) for k, p in files.items()} == {
        "scans": "scans", "lidar-csv": "lidar-csv", "measured": "measured", "layout": "layout",
        "unknown": None, "bag": "bag", "ros1": "bag"}
    assert set(KINDS) >= {"map", "mission", "layout", "scans", "dxf", "bag", "lidar-csv", "measured"}


def test_unsure_or_expected_passes_and_another_kind_is_refused_at_its_telltale_line(files, tmp_path):
    refuse_other_kind(files["unknown"], "map")  # cannot tell: the reader reports the file's own problems
    refuse_other_kind(tmp_path / "missing.yaml", "map")  # neither: the reader says it does not exist
    refuse_other_kind(files["layout"], "layout")
    with pytest.raises(InputError) as exc:
        refuse_other_kind(files["layout"], "map")
    (issue,) = exc.value.issues
    assert (issue.line, issue.path) == (2, "kind")
    assert issue.message == "this is a layout file, not a map file; a map file is expected here"
    assert "locate LAYOUT SCANS.json" in (issue.hint or "")
