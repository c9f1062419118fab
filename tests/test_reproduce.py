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
    assert names == ["no_collision", "distance_above_minimum", "target_speed_within_v_max", "target_radius_within_r_c_min",
                     "smooth_formation", "both_shapes_reached_and_kept", "converges_while_reconfiguring", "commands_smooth",
                     "leader_within_eq29_30", "fig9_pair_safe"]
    for c in data["claims"]:
        assert set(c) == {"claim", "paper", "measured", "bound", "sense", "unit", "margin", "pass"} and isinstance(c["pass"], bool)
        if c["margin"] is not None:  # the margin is the claim's slack: >= 0 exactly when it passes
            assert (c["margin"] >= -1e-9) == c["pass"]
    by_name = {c["claim"]: c for c in data["claims"]}
    # 15 s is too short to go triangle -> line -> triangle: that claim fails, and so does the command
    assert not by_name["both_shapes_reached_and_kept"]["pass"] and rc == 1
    assert by_name["no_collision"]["pass"] and by_name["fig9_pair_safe"]["measured"] == pytest.approx(0.894427191, abs=1e-6)
    for name in FIGURES:
        png = (tmp_path / name).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    assert "FAIL  both_shapes_reached_and_kept" in capsys.readouterr().out


def test_the_readme_says_what_a_fresh_run_measures():
    """The README's "Measured" paragraph and claims table quote one full expert run on paper: recompute it
    and find every figure in the text, so a change of the expert cannot leave them stale."""
    from pathlib import Path

    from fleet_env.reproduce import claims, measured, run_paper

    readme = Path(__file__).resolve().parents[1] / "README.md"
    text = readme.read_text()
    para = text[text.index("## Measured"):text.index("Speed, through public APIs")]
    series = run_paper()
    m = measured(series)
    flat = " ".join(para.split())
    assert m["contacts"] == 0 and "no collision" in flat
    for phrase in (f"closest vehicles {m['min_vehicle_distance_m']:.2f} m apart",
                   f"at most\n{m['max_tracking_error_after_10s_m']:.2f} m",
                   f"mean {m['mean_tracking_error_m']:.2f} m",
                   f"settle (5 %) in {m['settling_times_s'][0]:.1f} s and {m['settling_times_s'][1]:.1f} s",
                   f"({m['max_tracking_error_reconfiguring_m']:.2f} m while a reconfiguration runs",
                   f"at most {m['max_speed_change_per_step_m_s']:.3f} m/s and {m['max_steering_change_per_step_rad']:.3f} rad per step"):
        assert " ".join(phrase.split()) in flat, phrase
    assert len(m["settling_times_s"]) == 2
    table = text[text.index("| claim | measured | bound | margin |"):text.index("![Fig. 12]")]
    rows = {c["claim"]: c for c in claims(series)}
    for name, fmt in (("distance_above_minimum", "{:.2f} m"), ("target_speed_within_v_max", "{:.2f} m/s"),
                      ("target_radius_within_r_c_min", "{:.2f} m"), ("smooth_formation", "{:.3f} m"),
                      ("both_shapes_reached_and_kept", "{:.3f} m"), ("converges_while_reconfiguring", "{:.3f} m"),
                      ("commands_smooth", "{:.2f}"), ("leader_within_eq29_30", "{:.2f}"), ("fig9_pair_safe", "{:.2f} m")):
        c = rows.get(name) or {"measured": 0.8944271909999159, "margin": (0.8944271909999159 - 0.5) / 0.5}
        line = next((ln for ln in table.splitlines() if f"| {fmt.format(c['measured'])}" in ln), None)
        assert line is not None, name
        assert f"| {100 * c['margin']:+.0f} %" in line, name
    assert f"| {rows['no_collision']['measured']} steps with a contact |" in table


def test_the_target_claims_can_fail():
    """The attainability claims read the targets' velocities, which nothing clips: a target pushed past
    v_max or into a tight turn fails them."""
    import numpy as np

    from fleet_env.reproduce import claims, run_paper

    series = run_paper(max_steps=50)
    ok = {c["claim"]: c["pass"] for c in claims(series)}
    assert ok["target_speed_within_v_max"] and ok["target_radius_within_r_c_min"]
    series["target_velocity"] = series["target_velocity"] * np.array([3.0, 1.0])  # v_T 3x at the same omega_T
    bad = {c["claim"]: c for c in claims(series)}
    assert not bad["target_speed_within_v_max"]["pass"]
    series["target_velocity"][..., 1] = series["target_velocity"][..., 0] / 1.0  # radius 1 m < r_c_min
    assert not {c["claim"]: c["pass"] for c in claims(series)}["target_radius_within_r_c_min"]


def test_the_command_reconfiguration_and_leader_claims_can_fail():
    """They read the expert's own commands (before the world's actuator limits), the tracking error while
    the SFR runs and the leader's recorded poses: a command jump, an error during a reconfiguration and a
    leader moved too fast each fail their claim."""
    import numpy as np

    from fleet_env.reproduce import claims, run_paper

    series = run_paper(max_steps=400)  # the first reconfiguration starts at ~9 s (and can end by 40 s)
    ok = {c["claim"]: c["pass"] for c in claims(series)}
    assert ok["commands_smooth"] and ok["converges_while_reconfiguring"] and ok["leader_within_eq29_30"]
    jumped = dict(series, command=series["command"].copy())
    jumped["command"][120, 0, 1] += 0.2  # [rad] one steering command off by twice the per-step limit
    assert not {c["claim"]: c["pass"] for c in claims(jumped)}["commands_smooth"]
    off = dict(series, error=series["error"].copy())
    off["error"][np.flatnonzero(series["reconfiguring"])[-1], 0] = 0.8  # [m] while reconfiguring
    assert not {c["claim"]: c["pass"] for c in claims(off)}["converges_while_reconfiguring"]
    fast = dict(series, pose=series["pose"].copy())
    fast["pose"][:, 0, :2] *= 1.5  # the leader covers 1.5x the distance in the same time
    assert not {c["claim"]: c["pass"] for c in claims(fast)}["leader_within_eq29_30"]


def test_a_contact_of_the_leader_alone_counts():
    import fleet_env
    from fleet_env.reproduce import any_contact

    env = fleet_env.parallel_env("paper")
    env.reset(seed=0)
    assert not any_contact(env)
    env.engine.hit[0, 0] = True  # (the leader's row: no follower's info reports it)
    assert any_contact(env)
