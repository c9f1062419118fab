"""`fleet-env reproduce`: every figure file and a well-formed claims file."""

import json

import pytest

from fleet_env.cli import main

FIGURES = ["fig12_trajectories.png", "fig13a_distances.png", "fig13b_formation.png", "fig13c_commands.png", "fig9_sfr.png"]


def test_reproduce_on_a_short_horizon(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    rc = main(["reproduce", "--out", str(tmp_path), "--max-steps", "150"])
    data = json.loads((tmp_path / "claims.json").read_text())
    assert data["steps"] == 150
    names = [c["claim"] for c in data["claims"]]
    assert names == ["no_collision", "distance_above_minimum", "speed_within_v_max", "radius_within_r_c_min",
                     "smooth_formation", "both_shapes_reached_and_kept", "fig9_pair_safe", "fig9_m12"]
    for c in data["claims"]:
        assert set(c) == {"claim", "paper", "measured", "unit", "pass"} and isinstance(c["pass"], bool)
    by_name = {c["claim"]: c for c in data["claims"]}
    # 15 s is too short to go triangle -> line -> triangle: that claim fails, and so does the command
    assert not by_name["both_shapes_reached_and_kept"]["pass"] and rc == 1
    assert by_name["no_collision"]["pass"] and by_name["fig9_m12"]["measured"] == pytest.approx(1.0)
    for name in FIGURES:
        png = (tmp_path / name).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    assert "FAIL  both_shapes_reached_and_kept" in capsys.readouterr().out
