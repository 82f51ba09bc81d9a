"""``reflectorcli locate`` and ``reflectorcli scan`` end to end: JSON shapes, exit codes, errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers_cli import ROOT, run_cli
from helpers_logs import ANGLES, synth_frame, write_bag

from reflectorcli.planning.placement import generate_layout
from reflectorcli.model.topology import load_map

PAPER = ROOT / "maps" / "paper-1m.yaml"
FIX_KEYS = {"ok", "x", "y", "heading_deg", "std_m", "used", "rejected", "reason"}


@pytest.fixture(scope="module")
def paper():
    topo = load_map(PAPER)
    return topo, generate_layout(topo)


def scan_of(lay, pose, radius=6.0, extra=()):
    d = lay.xy - np.asarray(pose[:2])
    r = np.hypot(d[:, 0], d[:, 1])
    sel = r < radius
    dets = [[float(a), math.degrees(float(b))] for a, b in zip(r[sel], np.arctan2(d[sel, 1], d[sel, 0]) - pose[2])]
    return dets + [list(e) for e in extra]


def write_scans(tmp_path, scans):
    p = tmp_path / "scans.json"
    p.write_text(json.dumps({"scans": scans}, indent=1))
    return p


def test_locate_json_shape_and_exit_codes(tmp_path, paper):
    _, lay = paper
    truth = [(5.3, 0.1, 0.2), (12.0, 3.0, math.pi / 2)]
    scans = [{"prior": [x + 0.05, y - 0.03, math.degrees(h) + 1], "detections": scan_of(lay, (x, y, h))}
             for x, y, h in truth]
    p = write_scans(tmp_path, scans)
    res = run_cli("locate", PAPER, p, "--json")
    assert res.exit_code == 0, res.stderr
    obj = res.json()
    assert list(obj) == ["fixes"]
    assert len(obj["fixes"]) == 2
    for f, (x, y, h) in zip(obj["fixes"], truth):
        assert FIX_KEYS <= set(f)
        assert f["ok"] is True and f["reason"] == ""
        assert f["x"] == pytest.approx(x, abs=1e-6) and f["y"] == pytest.approx(y, abs=1e-6)
        assert f["heading_deg"] == pytest.approx(math.degrees(h), abs=1e-5)
        assert all(isinstance(i, str) and i.startswith("R_") for i in f["used"])
        assert f["rejected"] == 0 and f["std_m"] > 0
    # one scan refused -> exit 1, with its reason and nulls
    scans.append({"prior": [5.3, 0.1, 0], "detections": [[3.0, 40.0]]})
    res = run_cli("locate", PAPER, write_scans(tmp_path, scans), "--json")
    assert res.exit_code == 1
    last = res.json()["fixes"][-1]
    assert last["ok"] is False and last["x"] is None and last["reason"]
    assert last["rejected"] == 1 and last["used"] == []


def test_locate_with_a_layout_file_and_table(tmp_path, paper):
    _, lay = paper
    out = tmp_path / "paper.layout.yaml"
    assert run_cli("layout", PAPER, "-o", out).exit_code == 0
    p = write_scans(tmp_path, [{"prior": [5.3, 0.1, 0], "detections": scan_of(lay, (5.3, 0.1, 0.0), extra=[(2.2, 170.0)])}])
    res = run_cli("locate", out, p)
    assert res.exit_code == 0, res.stderr
    assert "1 fixed" in res.stdout and "0 refused" in res.stdout
    res = run_cli("locate", out, p, "--json")
    f = res.json()["fixes"][0]
    assert f["ok"] and f["rejected"] == 1


def test_locate_bad_scans_are_located_exit_2(tmp_path):
    p = tmp_path / "scans.json"
    p.write_text('{"scans": [\n  {"prior": [1, 2],\n   "detections": [[1, 2, 3]]}\n]}')
    res = run_cli("locate", PAPER, p, "--json")
    assert res.exit_code == 2
    assert res.stdout == ""
    assert "scans.json:2: scans[0].prior:" in res.stderr
    assert "scans.json:3: scans[0].detections[0]:" in res.stderr
    assert "Traceback" not in res.stderr
    p.write_text('{"scans": [\n  {"prior": [1, 2, 3] "detections": []}\n]}')
    res = run_cli("locate", PAPER, p)
    assert res.exit_code == 2 and "scans.json:2: <file>: JSON syntax error" in res.stderr
    res = run_cli("locate", PAPER, tmp_path / "missing.json")
    assert res.exit_code == 2 and "not found" in res.stderr
    res = run_cli("locate", tmp_path / "missing.yaml", p)
    assert res.exit_code == 2


def test_locate_many_scans_batched(tmp_path, paper):
    topo, lay = paper
    from reflectorcli.localize.localizer import simulate_detections

    rng = np.random.default_rng(4)
    scans, truth = [], []
    for _ in range(300):
        t = np.array([rng.uniform(1, 29), 3.0 * rng.integers(0, 3), rng.uniform(-3, 3)])
        r, b, _ = simulate_detections(lay.xy, t, rng, range_std_m=topo.lidar.range_noise,
                                      bearing_std_rad=topo.lidar.bearing_noise, max_range_m=8.0, n_false=2)
        scans.append({"prior": [t[0] + 0.02, t[1] - 0.02, math.degrees(t[2]) + 0.3],
                      "detections": [[float(a), math.degrees(float(c))] for a, c in zip(r, b)]})
        truth.append(t)
    res = run_cli("locate", PAPER, write_scans(tmp_path, scans), "--json")
    fixes = res.json()["fixes"]
    assert len(fixes) == 300
    ok = [f for f in fixes if f["ok"]]
    assert len(ok) >= 297
    err = [math.hypot(f["x"] - t[0], f["y"] - t[1]) for f, t in zip(fixes, truth) if f["ok"]]
    assert np.sqrt(np.mean(np.square(err))) < 0.01


def test_locate_json_bytes_are_the_per_scan_reference(tmp_path, paper):
    """The --json output built from the batch arrays, byte for byte: the previous implementation
    (a ``Fix`` and a ``fix_json`` dict per scan through ``json.dumps``), and per scan the
    one-scan ``Localizer.locate``, on a few hundred scans with refusals."""
    from reflectorcli.localize.output import CHUNK, fix_json
    from reflectorcli.planning.placement import load_reflector_source
    from reflectorcli.localize.localizer import Localizer, simulate_detections
    from reflectorcli.io.scans import load_scans

    topo, lay = paper
    rng = np.random.default_rng(11)
    scans = []
    for k in range(300):
        t = np.array([rng.uniform(1, 29), 3.0 * rng.integers(0, 3), rng.uniform(-3, 3)])
        r, b, _ = simulate_detections(lay.xy, t, rng, range_std_m=topo.lidar.range_noise,
                                      bearing_std_rad=topo.lidar.bearing_noise, max_range_m=8.0,
                                      n_false=int(rng.integers(0, 4)), miss_prob=0.1)
        off = 0.6 if k % 37 == 5 else 0.02  # some priors wrong: refused
        keep = 1 if k % 41 == 7 else (0 if k % 53 == 9 else len(r))  # too few detections: refused
        scans.append({"prior": [round(float(t[0]) + off, 4), round(float(t[1]) - 0.02, 4),
                                round(math.degrees(t[2]) + 0.3, 3)],
                      "detections": [[round(float(a), 4), round(math.degrees(float(c)), 4)]
                                     for a, c in zip(r[:keep], b[:keep])]})
    p = write_scans(tmp_path, scans)
    res = run_cli("locate", PAPER, p, "--json")
    assert res.exit_code == 1
    lay2, lidar, _ = load_reflector_source(PAPER)
    loc = Localizer.from_layout(lay2, lidar, prior_position_gate_m=None, prior_heading_gate_rad=math.radians(3.0))
    ss = load_scans(p)
    old = []
    for s in range(0, len(ss), CHUNK):
        e = min(s + CHUNK, len(ss))
        n = max(int(ss.counts[s:e].max()), 1)
        old.extend(fix_json(f, loc.ids_of) for f in loc.locate_batch(ss.priors[s:e], ss.ranges[s:e, :n],
                                                                       ss.bearings[s:e, :n]).fixes())
    assert sum(not f["ok"] for f in old) >= 10 and sum(f["ok"] for f in old) >= 250
    assert res.stdout == json.dumps({"fixes": old}, ensure_ascii=False, allow_nan=False) + "\n"
    got = res.json()["fixes"]
    for k, s in enumerate(scans):
        if not s["detections"]:
            continue  # (a one-scan call without detections reports chi2 null, a batch row 0.0)
        d = np.array(s["detections"], float)
        pr = s["prior"]
        one = fix_json(loc.locate((pr[0], pr[1], math.radians(pr[2])), d[:, 0], np.radians(d[:, 1])), loc.ids_of)
        assert json.dumps(got[k]) == json.dumps(one), k


@pytest.mark.parametrize("named", [True, False])
def test_locate_json_is_json_dumps_byte_for_byte(paper, named):
    """Ids with quotes, backslashes, control and non-ASCII characters, or no ids at all; numbers
    Python writes with an exponent (msgspec alone would not); no fixes at all: the document
    msgspec encodes is json.dumps of fix_json, fix by fix."""
    from reflectorcli.localize.output import fix_json, locate_json
    from reflectorcli.localize.localizer import Localizer, pad_scans

    topo, lay = paper
    ids = [f'r"{k}\\\tü{k}\x01' if k % 3 else f"R{k}" for k in range(len(lay))] if named else None
    loc = Localizer(lay.xy, range_std_m=0.01, bearing_std_rad=math.radians(0.1), max_range_m=8.0, ids=ids)
    poses = [(5.3, 0.1, 0.2), (12.0, 3.0, math.pi / 2), (20.0, 6.0, -1.0), (5.0, 0.0, 0.0)]
    scans = []
    for k, pose in enumerate(poses):
        d = np.array(scan_of(lay, pose)) if k < 3 else np.zeros((1, 2)) + [3.0, 40.0]
        scans.append((d[:, 0], np.radians(d[:, 1])))
    r, b = pad_scans(scans)
    fb = loc.locate_batch(np.array(poses) + [0.03, -0.02, 0.01], r, b)
    assert fb.ok.tolist() == [True, True, True, False]

    def reference(batches):
        return json.dumps({"fixes": [fix_json(f, loc.ids_of) for b in batches for f in b.fixes()]},
                          ensure_ascii=False) + "\n"

    assert locate_json([fb], loc.ids_of) == reference([fb])
    assert locate_json([fb, fb], loc.ids_of) == reference([fb, fb])
    # numbers near zero and huge ones: 6.1e-05, -3e-07, 1e+16 ... as repr writes them
    odd = type(fb)(*(getattr(fb, f).copy() for f in ("ok", "pose", "cov", "std_m", "assoc", "n_det", "rejected",
                                                      "code", "chi2", "dof")))
    odd.pose[:3] = [[6.1e-05, -3e-07, 2e-06], [1e-4, 9.99999e-05, 0.0], [123456.000001, -0.0, 1e-12]]
    odd.std_m[:3] = [1.23457e-05, 5e-324, 0.0001]
    odd.chi2[:4] = [1e16, 2.5e20, 9.99999e15, 1e-9]
    text = locate_json([odd], loc.ids_of)
    assert text == reference([odd])
    assert '"x": 6.1e-05' in text and '"chi2": 1e+16' in text and '"std_m": 1.23457e-05' in text
    empty = type(fb)(*(getattr(fb, f)[:0] for f in ("ok", "pose", "cov", "std_m", "assoc", "n_det", "rejected",
                                                    "code", "chi2", "dof")))
    assert locate_json([empty], loc.ids_of) == locate_json([], loc.ids_of) == '{"fixes": []}\n'
    assert locate_json([empty, fb], loc.ids_of) == reference([fb])


def test_locate_noise_options(tmp_path, paper):
    _, lay = paper
    p = write_scans(tmp_path, [{"prior": [5.3, 0.1, 0], "detections": scan_of(lay, (5.3, 0.1, 0.0))}])
    a = run_cli("locate", PAPER, p, "--json").json()["fixes"][0]["std_m"]
    b = run_cli("locate", PAPER, p, "--json", "--range-noise-m", "0.02", "--bearing-noise-deg", "0.2").json()
    assert b["fixes"][0]["std_m"] == pytest.approx(2 * a, rel=1e-3)


# ----------------------------------------------------------------------------- scan


def test_scan_json_shape(tmp_path):
    bag = tmp_path / "r.bag"
    write_bag(bag, 1, [synth_frame([(1.0, 0.2), (2.0, -0.5)]) for _ in range(2)])
    res = run_cli("scan", bag, "--radius-m", "0.045", "--json")
    assert res.exit_code == 0, res.stderr
    obj = res.json()
    assert obj["frames"] == 2
    assert len(obj["detections"]) == 4
    for d in obj["detections"]:
        assert {"frame", "t", "range_m", "bearing_deg", "hits"} <= set(d)
        assert isinstance(d["hits"], int) and d["hits"] > 0
    near = sorted(d["range_m"] for d in obj["detections"] if d["frame"] == 0)
    assert near == pytest.approx([math.hypot(1.0, 0.2), math.hypot(2.0, -0.5)], abs=2e-5)
    res = run_cli("scan", bag, "--radius-m", "0.045")
    assert res.exit_code == 0 and "4 reflector detections" in res.stdout


def test_scan_located_on_a_map(tmp_path, paper):
    _, lay = paper
    # the lidar at (5.3, 0.1) heading +x sees the paper map's reflectors within 4 m
    pose = np.array([5.3, 0.1, 0.0])
    rel = lay.xy[np.hypot(*(lay.xy - pose[:2]).T) < 4.0] - pose[:2]
    frames = [synth_frame([tuple(c) for c in rel], radius=0.04, wall=20.0) for _ in range(2)]
    rng_, inten = frames[0]
    assert np.isfinite(rng_).all() and len(ANGLES) == len(inten)
    csv = tmp_path / "s.csv"
    rows = [f"{k},{math.degrees(a):.6f},{x:.6f},{v:.0f}" for k, (r, i) in enumerate(frames)
            for a, x, v in zip(ANGLES, r, i)]
    csv.write_text("frame,angle_deg,range_m,intensity\n" + "\n".join(rows) + "\n")
    res = run_cli("scan", csv, "--map", PAPER, "--prior", "5.35,0.05,1", "--json")
    assert res.exit_code == 0, res.stderr
    fixes = res.json()["fixes"]
    assert len(fixes) == 2
    for f in fixes:
        # beams only cover 270 degrees and hide reflectors behind others: some are not seen
        assert f["ok"], f["reason"]
        assert f["x"] == pytest.approx(5.3, abs=2e-3) and f["y"] == pytest.approx(0.1, abs=2e-3)


@pytest.mark.parametrize("args, message", [
    (("--prior", "1,2,3"), "--prior needs --map"),
    (("--map", PAPER, "--prior", "1,2"), "--prior must be x,y,heading_deg"),
])
def test_scan_usage_errors(tmp_path, args, message):
    csv = tmp_path / "s.csv"
    csv.write_text("angle_deg,range_m,intensity\n0,1,2\n")
    res = run_cli("scan", csv, *args)
    assert res.exit_code == 2
    assert message in res.stderr


def test_scan_bad_log_exit_2(tmp_path):
    csv = tmp_path / "s.csv"
    csv.write_text("angle_deg,range_m,intensity\n0,1,2\n0,oops,2\n")
    res = run_cli("scan", csv, "--json")
    assert res.exit_code == 2 and res.stdout == ""
    assert "s.csv:3: range_m: not a number" in res.stderr


def test_edge_filter_leaves_out_detections_behind_nearer_ones(tmp_path, paper):
    """--edge-filter: the point detections of scan_of include poles that overlap nearer ones in
    angle (a real lidar would return their visible part's biased centre); with the flag those are
    rejected, the fix still holds; without it every detection is used."""
    _, lay = paper
    x, y, h = 5.3, 0.1, 0.0
    p = write_scans(tmp_path, [{"prior": [x + 0.02, y - 0.01, 0.5], "detections": scan_of(lay, (x, y, h))}])
    plain = run_cli("locate", PAPER, p, "--json").json()["fixes"][0]
    filt = run_cli("locate", PAPER, p, "--json", "--edge-filter").json()["fixes"][0]
    assert plain["ok"] and filt["ok"]
    assert plain["rejected"] == 0 and filt["rejected"] > 0
    assert len(filt["used"]) == len(plain["used"]) - filt["rejected"]
    assert filt["x"] == pytest.approx(x, abs=1e-6) and filt["y"] == pytest.approx(y, abs=1e-6)


def test_locate_without_prior_is_global(tmp_path, paper):
    """A scan with "prior": null or without "prior" is localized globally: mode "global"; on the
    paper map's periodic rows it is refused as ambiguous with its look-alike poses."""
    _, lay = paper
    x, y, h = 5.3, 0.1, 0.0
    dets = scan_of(lay, (x, y, h))
    p = write_scans(tmp_path, [{"prior": None, "detections": dets}, {"detections": dets},
                               {"prior": [x + 0.02, y - 0.01, 0.5], "detections": dets}])
    res = run_cli("locate", PAPER, p, "--json")
    assert res.exit_code in (0, 1), res.stderr
    fixes = res.json()["fixes"]
    assert [f["mode"] for f in fixes] == ["global", "global", "tracking"]
    assert fixes[2]["ok"]
    for f in fixes[:2]:
        assert set(f) >= {"ok", "x", "y", "heading_deg", "std_m", "used", "rejected", "reason", "chi2", "dof"}
        if f["ok"]:
            assert f["x"] == pytest.approx(x, abs=0.05) and f["y"] == pytest.approx(y, abs=0.05)
        else:
            assert f["reason"] in ("ambiguous", "no_match", "too_few")
            if f["reason"] == "ambiguous":
                assert len(f["alike"]) >= 2 and all(len(a) == 3 for a in f["alike"])
    table = run_cli("locate", PAPER, p)
    assert "global: 2 scans without a prior" in table.stdout
    assert "mode" in table.stdout


def test_scan_on_a_map_without_prior_gives_poses(tmp_path, paper):
    _, lay = paper
    pose = np.array([5.3, 0.1, 0.0])
    rel = lay.xy[np.hypot(*(lay.xy - pose[:2]).T) < 4.0] - pose[:2]
    frames = [synth_frame([tuple(c) for c in rel], radius=0.04, wall=20.0) for _ in range(2)]
    csv = tmp_path / "s.csv"
    rows = [f"{k},{math.degrees(a):.6f},{x:.6f},{v:.0f}" for k, (r, i) in enumerate(frames)
            for a, x, v in zip(ANGLES, r, i)]
    csv.write_text("frame,angle_deg,range_m,intensity\n" + "\n".join(rows) + "\n")
    res = run_cli("scan", csv, "--map", PAPER, "--json")
    assert res.exit_code == 0, res.stderr
    obj = res.json()
    assert "fixes" not in obj
    assert [p["frame"] for p in obj["poses"]] == [0, 1]
    for p in obj["poses"]:
        assert set(p) == {"frame", "t", "ok", "x", "y", "heading_deg", "std_m", "mode", "reason"}
        if p["ok"]:  # a unique answer must be the truth
            assert p["x"] == pytest.approx(5.3, abs=0.05) and p["y"] == pytest.approx(0.1, abs=0.05)
        else:
            assert p["reason"] and p["mode"] == "global"
    table = run_cli("scan", csv, "--map", PAPER)
    assert "tracked against" in table.stdout and "global localization" in table.stdout
