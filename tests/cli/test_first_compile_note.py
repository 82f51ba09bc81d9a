"""The first run on a machine compiles the simulator's kernels (10-20 s): run says so first."""

from __future__ import annotations

from helpers_cli import ROOT, run_cli

import reflectorcli.sim.lidar_kernel as lk


def test_run_says_it_compiles_when_the_kernels_are_not_cached(monkeypatch):
    monkeypatch.setattr(lk, "kernels_cached", lambda: False)
    res = run_cli("run", ROOT / "missions" / "tune-poor-gains.yaml", "--json")
    assert "compiling the simulator's kernels" in res.stderr
    assert res.json()["mission"] == "tune-poor-gains"  # stdout stays the JSON alone


def test_run_is_quiet_about_it_once_they_are():
    run_cli("run", ROOT / "missions" / "tune-poor-gains.yaml", "--json")  # compiles them if need be
    assert lk.kernels_cached()
    res = run_cli("run", ROOT / "missions" / "tune-poor-gains.yaml", "--json")
    assert "compiling" not in res.stderr
