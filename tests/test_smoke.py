from conftest import MAPS, run_cli


def test_help_lists_commands():
    res = run_cli("--help")
    assert res.exit_code == 0
    assert "layout" in res.stdout


def test_version():
    res = run_cli("--version")
    assert res.exit_code == 0 and res.stdout.startswith("reflectorcli ")


def test_every_map_lays_out():
    assert len(MAPS) >= 3
    for m in MAPS:
        res = run_cli("layout", m, "--json")
        assert res.exit_code == 0, res.stderr
        assert res.json()["reflectors"]
