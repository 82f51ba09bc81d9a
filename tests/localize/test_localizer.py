"""Position fixes: the paper's two-reflector fix, the least-squares fix, association and refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers_cli import ROOT

from reflectorcli.planning.placement import generate_layout
from reflectorcli.geometry.fisher import fisher_information
from reflectorcli.localize.localizer import REASONS, Fix, Localizer, pad_scans, simulate_detections, two_reflector_fix, two_reflector_fix_sines
from reflectorcli.model.topology import load_map

EXACT = dict(range_std_m=0.01, bearing_std_rad=math.radians(0.1))


@pytest.fixture(scope="module")
def paper():
    topo = load_map(ROOT / "maps" / "paper-1m.yaml")
    return topo, generate_layout(topo)


def measure(xy, pose):
    """Exact range and bearing (rad, relative to the heading) from ``pose`` to points ``xy``."""
    xy = np.atleast_2d(np.asarray(xy, float))
    d = xy - np.asarray(pose[:2])
    return np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 1], d[:, 0]) - pose[2]


def near(lay, pose, radius):
    d = np.hypot(*(lay.xy - np.asarray(pose[:2])).T)
    return np.flatnonzero(d < radius)


# ----------------------------------------------------------------------------- the paper's fix


@pytest.mark.parametrize("pose", [(3.2, 2.2, 0.1), (3.2, 3.2, -0.2), (4.0, 2.0, 0.0), (2.1, 1.7, 0.6)])
@pytest.mark.parametrize("line_heading", [0.0, math.pi / 2, math.pi, -math.pi / 2, 0.3])
def test_two_reflector_fix_exact(pose, line_heading):
    # a grid line ahead along `line_heading`, with A on the left and B on the right, 1 m apart
    c, s = math.cos(line_heading), math.sin(line_heading)
    rot = np.array([[c, -s], [s, c]])
    a_xy = rot @ np.array([5.0, 2.5])
    b_xy = rot @ np.array([5.0, 1.5])
    p = np.r_[rot @ np.array(pose[:2]), pose[2] + line_heading]
    (d1, d2), (alpha, beta) = measure([a_xy, b_xy], p)
    for fix in (two_reflector_fix, two_reflector_fix_sines):
        x, y, h = fix(a_xy, b_xy, d1, alpha, d2, beta)
        assert x == pytest.approx(p[0], abs=1e-9)
        assert y == pytest.approx(p[1], abs=1e-9)
        assert math.remainder(h - p[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_two_reflector_fix_formulas_as_written():
    # METHOD.md §3 in the grid line's frame: A = (0, +w/2), B = (0, -w/2), C = (-k, y)
    w = 1.0
    yc, k = 0.13, 2.4
    ac = math.hypot(k, w / 2 - yc)
    bc = math.hypot(k, w / 2 + yc)
    alpha, beta = math.atan2(w / 2 - yc, k), math.atan2(-w / 2 - yc, k)
    x, y, h = two_reflector_fix((0, w / 2), (0, -w / 2), ac, alpha, bc, beta)
    assert y == pytest.approx((bc**2 - ac**2) / (2 * w), abs=1e-12)
    assert -x == pytest.approx(math.sqrt(ac**2 - (w / 2 - y) ** 2), abs=1e-12)
    assert h == pytest.approx(0.0, abs=1e-12)


# ----------------------------------------------------------------------------- least squares


def test_exact_data_gives_exact_pose(paper):
    _, lay = paper
    loc = Localizer(lay.xy, **EXACT)
    for truth in [(5.3, 0.1, 0.05), (12.0, 3.0, math.pi / 2), (20.4, 6.2, -2.9)]:
        idx = near(lay, truth, 8.0)
        r, b = measure(lay.xy[idx], truth)
        prior = (truth[0] + 0.06, truth[1] - 0.04, truth[2] + math.radians(1.5))
        fix = loc.locate(prior, r, b)
        assert fix.ok, fix.reason
        assert fix.x == pytest.approx(truth[0], abs=1e-9)
        assert fix.y == pytest.approx(truth[1], abs=1e-9)
        assert math.remainder(fix.heading - truth[2], 2 * math.pi) == pytest.approx(0, abs=1e-9)
        assert sorted(fix.used.tolist()) == sorted(idx.tolist())
        assert fix.rejected == 0
        assert fix.reason == ""
        assert fix.chi2 == pytest.approx(0.0, abs=1e-9)


def test_paper_fix_on_a_scan_is_exact(paper):
    _, lay = paper
    loc = Localizer(lay.xy, **EXACT)
    truth = (5.3, 0.1, 0.02)
    idx = near(lay, truth, 6.0)
    r, b = measure(lay.xy[idx], truth)
    f = loc.paper_fix(truth, r, b)
    assert f.ok
    assert (f.x, f.y) == pytest.approx(truth[:2], abs=1e-9)
    assert f.heading == pytest.approx(truth[2], abs=1e-9)
    # A and B are the nearest ahead, left and right: the next grid line's pair
    assert {tuple(lay.xy[k]) for k in f.used} == {(5.5, 0.5), (5.5, -0.5)}
    # bearings given in [0, 360) degrees mean the same
    g = loc.paper_fix(truth, r, np.mod(b, 2 * math.pi))
    assert g.ok and (g.x, g.y, g.heading) == pytest.approx((f.x, f.y, f.heading), abs=1e-9)
    # nothing on the right ahead: refused with its reason
    keep = ~((lay.xy[idx, 1] < 0) & (lay.xy[idx, 0] > truth[0]))
    h = loc.paper_fix(truth, r[keep], b[keep])
    assert not h.ok and h.reason == "no reflector pair ahead (left and right)"


def test_two_reflectors_are_enough(paper):
    _, lay = paper
    loc = Localizer(lay.xy, **EXACT)
    truth = (5.3, 0.1, 0.0)
    pair = np.array([lay.index["R_5.5_0.5"], lay.index["R_5.5_-0.5"]])
    r, b = measure(lay.xy[pair], truth)
    f = loc.locate(truth, r, b)
    assert f.ok
    assert (f.x, f.y, f.heading) == pytest.approx(truth, abs=1e-9)
    assert f.dof == 1


def test_noise_covariance_is_consistent(paper):
    """The normalised position error follows the covariance the fix reports (mean ~ 2 for 2-D).

    simulate_detections returns every reflector in range as a point, overlapping ones too (no
    rule 5); the edge filter, which would leave those out as biased, is off (from_layout's default)."""
    topo, lay = paper
    loc = Localizer.from_layout(lay, topo.lidar)
    rng = np.random.default_rng(3)
    ne, crlb_ratio = [], []
    for _ in range(300):
        truth = np.array([rng.uniform(2, 28), rng.choice([0.0, 3.0, 6.0]) + rng.normal(0, 0.05),
                          rng.uniform(-math.pi, math.pi)])
        r, b, t = simulate_detections(lay.xy, truth, rng, range_std_m=topo.lidar.range_noise,
                                      bearing_std_rad=topo.lidar.bearing_noise, max_range_m=8.0)
        f = loc.locate(truth + [0.03, -0.02, 0.01], r, b)
        assert f.ok, f.reason
        e = np.array([f.x - truth[0], f.y - truth[1]])
        ne.append(float(e @ np.linalg.solve(f.cov[:2, :2], e)))
        crlb = np.linalg.inv(fisher_information(truth, lay.xy[t], topo.lidar.range_noise, topo.lidar.bearing_noise))
        crlb_ratio.append(np.trace(f.cov[:2, :2]) / np.trace(crlb[:2, :2]))
    assert 1.6 < np.mean(ne) < 2.5
    # every detection associated: the reported covariance is the Cramér-Rao bound at the fix
    assert np.median(crlb_ratio) == pytest.approx(1.0, rel=0.02)


def test_batch_equals_one_by_one(paper):
    topo, lay = paper
    loc = Localizer.from_layout(lay, topo.lidar)
    rng = np.random.default_rng(11)
    priors, scans = [], []
    for _ in range(40):
        truth = np.array([rng.uniform(1, 29), 3.0 * rng.integers(0, 3), rng.uniform(-3, 3)])
        r, b, _ = simulate_detections(lay.xy, truth, rng, range_std_m=0.01, bearing_std_rad=0.002,
                                      max_range_m=rng.uniform(1.0, 10.0), n_false=2, miss_prob=0.1)
        priors.append(truth + rng.normal(0, [0.05, 0.05, 0.01]))
        scans.append((r, b))
    R, B = pad_scans(scans)
    batch = loc.locate_batch(np.array(priors), R, B, chunk=7)
    many = loc.locate_many(np.array(priors), scans)
    assert [f.used.tolist() for f in many] == [batch.fix(k).used.tolist() for k in range(len(scans))]
    assert [len(f.assoc) for f in many] == [len(r) for r, _ in scans]
    for k, (p, (r, b)) in enumerate(zip(priors, scans)):
        one = loc.locate(p, r, b)
        two = batch.fix(k)
        assert one.ok == two.ok and one.reason == two.reason
        assert one.used.tolist() == two.used.tolist()
        assert one.rejected == two.rejected
        if one.ok:
            assert (one.x, one.y, one.heading) == pytest.approx((two.x, two.y, two.heading), abs=1e-9)


# ----------------------------------------------------------------------------- false returns, wrong priors


def test_false_returns_are_rejected_not_absorbed(paper):
    _, lay = paper
    loc = Localizer(lay.xy, **EXACT)
    truth = (8.3, 0.12, 0.2)
    idx = near(lay, truth, 7.0)
    r, b = measure(lay.xy[idx], truth)
    # sunlight: returns far from any reflector; a shiny surface 12 cm beside a reflector,
    # whose own return is missing (inside the coarse gate, far outside the noise)
    fake_xy = np.array([[9.0, 0.0], [6.1, 1.9], [7.0, -0.02], [lay.xy[idx[0], 0] + 0.12, lay.xy[idx[0], 1]]])
    fr, fb = measure(fake_xy, truth)
    r = np.r_[r[1:], fr]
    b = np.r_[b[1:], fb]
    f = loc.locate(truth, r, b)
    assert f.ok
    assert f.rejected == 4
    assert set(f.used.tolist()) == set(idx[1:].tolist())
    assert (f.x, f.y, f.heading) == pytest.approx(truth, abs=1e-9)
    assert (f.assoc[-4:] == -1).all()


def test_false_return_among_the_nearest(paper):
    """A false return that is the nearest detection must not steer the coarse association."""
    _, lay = paper
    loc = Localizer(lay.xy, **EXACT)
    truth = (14.2, -0.05, 0.0)
    idx = near(lay, truth, 9.0)
    r, b = measure(lay.xy[idx], truth)
    fakes = np.array([[14.35, 0.3], [14.0, -0.3], [13.9, 0.2]])  # all nearer than any reflector
    fr, fb = measure(fakes, truth)
    f = loc.locate((14.25, 0.0, 0.01), np.r_[fr, r], np.r_[fb, b])
    assert f.ok
    assert f.rejected == 3
    assert (f.x, f.y, f.heading) == pytest.approx(truth, abs=1e-9)


@pytest.mark.parametrize("error", [(0.45, 0.0, 0.0), (0.0, 0.0, math.radians(20)), (0.5, 0.5, 0.0)])
def test_wrong_prior_is_refused(paper, error):
    _, lay = paper
    loc = Localizer(lay.xy, **EXACT)
    truth = np.array([10.0, 0.0, 0.0])  # centred between four reflectors: a symmetric spot
    idx = near(lay, truth, 6.0)
    r, b = measure(lay.xy[idx], truth)
    f = loc.locate(truth + error, r, b)
    if f.ok:  # a fix is only acceptable when it is the truth, never the prior or a blend
        assert (f.x, f.y) == pytest.approx(truth[:2], abs=1e-6)
    else:
        assert f.reason in REASONS[1:]
        assert np.isnan(f.x) and np.isnan(f.cov).all()


def test_prior_beyond_the_gate_is_refused_with_its_reason(paper):
    _, lay = paper
    loc = Localizer(lay.xy, **EXACT, prior_position_gate_m=0.1)
    truth = np.array([10.3, 0.1, 0.0])
    idx = near(lay, truth, 6.0)
    r, b = measure(lay.xy[idx], truth)
    f = loc.locate(truth + [0.25, 0.0, 0.0], r, b)
    assert not f.ok
    assert f.reason in (REASONS[1], REASONS[4])


# ----------------------------------------------------------------------------- refusals


def test_refusal_fewer_than_two(paper):
    _, lay = paper
    loc = Localizer(lay.xy, **EXACT)
    truth = (5.3, 0.1, 0.0)
    r, b = measure(lay.xy[[lay.index["R_5.5_0.5"]]], truth)
    for ranges, bearings in ((r, b), ([], []), ([3.0, 4.0], [2.0, -2.5])):
        f = loc.locate(truth, ranges, bearings)
        assert not f.ok
        assert f.reason == "fewer than two reflectors associated"
        assert np.isnan(f.cov).all() and np.isnan(f.std_m)
        assert f.used.dtype == np.int64 and len(f.used) == 0


def test_refusal_ambiguous():
    # a 1 m grid where three reflectors have a twin 8 cm away: a detection between twins
    # could be either, and those are all the scan shows
    grid = np.array([(x + 0.5, y + 0.5) for x in range(-5, 6) for y in range(-5, 6)], float)
    twins = grid[[60, 70, 80]] + [0.0, 0.08]
    loc = Localizer(np.r_[grid, twins], **EXACT)
    truth = (0.1, 0.2, 0.3)
    r, b = measure(grid[[60, 70, 80]] + [0.0, 0.04], truth)
    f = loc.locate(truth, r, b)
    assert not f.ok
    assert f.reason == "ambiguous association"
    # with one more clear reflector in view, still not enough unambiguous ones
    r2, b2 = measure(grid[[10]], truth)
    f = loc.locate(truth, np.r_[r, r2], np.r_[b, b2])
    assert f.reason == "ambiguous association"
    # with three clear reflectors the fix goes ahead without the ambiguous detections
    r3, b3 = measure(grid[[10, 20, 30]], truth)
    f = loc.locate(truth, np.r_[r, r3], np.r_[b, b3])
    assert f.ok and f.rejected == 3
    assert (f.x, f.y, f.heading) == pytest.approx(truth, abs=1e-9)


def test_refusal_residuals_inconsistent_with_noise(paper):
    _, lay = paper
    loc = Localizer(lay.xy, range_std_m=0.001, bearing_std_rad=math.radians(0.01))
    rng = np.random.default_rng(5)
    truth = np.array([6.2, 0.1, 0.3])
    # the lidar is 8x noisier than the localizer was told
    r, b, _ = simulate_detections(lay.xy, truth, rng, range_std_m=0.008, bearing_std_rad=math.radians(0.08),
                                  max_range_m=10.0)
    f = loc.locate(truth, r, b)
    assert not f.ok
    assert f.reason == "residuals inconsistent with the lidar noise"
    assert f.chi2 > f.dof


def test_fix_fields(paper):
    topo, lay = paper
    loc = Localizer.from_layout(lay, topo.lidar)
    assert loc.ids == lay.ids
    truth = (5.3, 0.1, 0.0)
    idx = near(lay, truth, 5.0)
    r, b = measure(lay.xy[idx], truth)
    f = loc.locate(truth, r, b)
    assert isinstance(f, Fix)
    assert f.cov.shape == (3, 3)
    assert np.allclose(f.cov, f.cov.T)
    assert f.std_m == pytest.approx(math.sqrt(np.linalg.eigvalsh(f.cov[:2, :2]).max()))
    assert f.assoc.shape == (len(idx),)
    assert loc.ids_of(f.used) == [lay.ids[k] for k in f.used]
    with pytest.raises(ValueError):
        loc.locate(truth, [1.0, 2.0], [0.1])


def test_out_of_range_detections_are_rejected(paper):
    _, lay = paper
    loc = Localizer(lay.xy, **EXACT, max_range_m=5.0)
    truth = (5.3, 0.1, 0.0)
    idx = near(lay, truth, 8.0)
    r, b = measure(lay.xy[idx], truth)
    f = loc.locate(truth, r, b)
    assert f.ok
    assert f.rejected == int((r > 5.0).sum()) > 0


@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.parametrize("prior", [(1e300, 0.0, 0.0), (math.nan, 0.0, 0.0), (0.0, 0.0, 1e300), (1e7, -1e7, 0.0)])
def test_absurd_priors_are_refused_quietly(paper, prior):
    _, lay = paper
    loc = Localizer(lay.xy, **EXACT)
    r, b = measure(lay.xy[near(lay, (5.3, 0.1), 5.0)], (5.3, 0.1, 0.0))
    f = loc.locate(prior, np.r_[r, 1e300], np.r_[b, 0.0])
    assert not f.ok and f.reason


def test_docstring_examples_run():
    import doctest

    import reflectorcli.localize.extract as extract
    import reflectorcli.localize.localizer as localizer

    for mod in (localizer, extract):
        res = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE)
        assert res.failed == 0 and res.attempted > 0, mod.__name__


def test_edge_filter_leaves_out_a_partly_hidden_pole_and_keeps_the_fix_honest():
    """Rule 5's edge in a real scan: a pole partly behind a nearer one returns the centre of its
    visible part (scan_echoes); the edge filter leaves that detection out, the fix stays within
    3 sigma; without the filter the biased bearing is in the fit."""
    from reflectorcli.geometry.visibility import LidarRule, scan_echoes

    rng = np.random.default_rng(0)
    # a row of poles 0.5 m to the left, 1 m apart, and a second row 0.5 m to the right: from the
    # row's start, the far poles of each row overlap the near ones in angle
    xy = np.array([(x, s * 0.5) for x in np.arange(1.0, 12.0) for s in (1, -1)] + [(3.0, 3.0), (6.0, -3.0)])
    radius = 0.04
    truth = np.array([0.0, 0.0, 0.0])
    rule = LidarRule(min_range=0.1, max_range=30.0, resolution=math.radians(0.1))
    e = scan_echoes(xy[:, 0] - truth[0], xy[:, 1] - truth[1], np.zeros(len(xy), np.int8), np.full(len(xy), radius),
                    np.zeros(len(xy)), np.ones(len(xy), bool), rule)
    assert (~e.clean).sum() >= 4  # some returns are biased
    sr, sb = 0.002, math.radians(0.02)
    r = e.range + rng.normal(0, sr, len(e))
    b = e.bearing + rng.normal(0, sb, len(e))
    with_filter = Localizer(xy, range_std_m=sr, bearing_std_rad=sb, reflector_radius_m=radius)
    without = Localizer(xy, range_std_m=sr, bearing_std_rad=sb)
    prior = truth + [0.01, -0.01, 0.002]
    f = with_filter.locate(prior, r, b)
    assert f.ok, f.reason
    used = set(np.flatnonzero(f.assoc >= 0).tolist())
    assert not used & set(np.flatnonzero(~e.clean).tolist())  # no biased detection in the fit
    err = np.array([f.x - truth[0], f.y - truth[1]])
    assert float(err @ np.linalg.solve(f.cov[:2, :2], err)) < 11.83  # inside its 3-sigma ellipse
    g = without.locate(prior, r, b)
    assert not g.ok or set(np.flatnonzero(g.assoc >= 0).tolist()) & set(np.flatnonzero(~e.clean).tolist())
