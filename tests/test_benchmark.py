"""The benchmark: well-formed tables on the tiny suite, the same results with 1 and 2 workers."""

import csv
import json

import pytest

from fleet_env import benchmark as bm
from fleet_env.cli import main


def test_tiny_suite_tables_are_well_formed(tmp_path, capsys):
    rc = main(["benchmark", "--policy", "expert", "--policy", "zero", "--suite", "tiny", "--episodes", "2", "--workers", "1", "--out", str(tmp_path)])
    assert rc == 0
    data = json.loads((tmp_path / "results.json").read_text())
    assert len(data["episodes"]) == 2 * 2 * 1 * 2  # policies x scenarios x conditions x episodes
    assert {e["seed"] for e in data["episodes"]} == {bm.BENCHMARK_SEED_BASE, bm.BENCHMARK_SEED_BASE + 1}
    table = data["table"]
    assert len(table) == 4
    for row in table:
        assert row["episodes"] == 2
        for m in bm.METRICS:
            assert m in row and m + "_ci95" in row
    rows = list(csv.DictReader(open(tmp_path / "results.csv")))
    assert len(rows) == 4 and set(rows[0]) == set(table[0])
    md = (tmp_path / "results.md").read_text().splitlines()
    assert md[0].startswith("Tracking error [m] over completed episodes") and md[2].startswith("| policy | paper | random N=2 |")
    full = md.index(next(line for line in md if line.startswith("| policy | scenario | condition | n | completed |")))
    assert len(md) == full + 2 + 4 and "±" in md[full + 2]


def test_results_do_not_depend_on_the_number_of_workers():
    one = bm.benchmark(["expert", "random"], "tiny", episodes=2, workers=1, progress=False)
    two = bm.benchmark(["expert", "random"], "tiny", episodes=2, workers=2, progress=False)
    assert one["episodes"] == two["episodes"]
    assert one["table"] == two["table"]


def test_benchmark_seeds_are_disjoint_from_training_and_evaluation_seeds():
    assert bm.BENCHMARK_SEED_BASE not in bm.TRAIN_SEEDS and bm.BENCHMARK_SEED_BASE not in bm.EVAL_SEEDS
    assert max(bm.TRAIN_SEEDS) < min(bm.EVAL_SEEDS) and max(bm.EVAL_SEEDS) < bm.BENCHMARK_SEED_BASE


def _episode(policy, err, free, route=1.0):
    return {"policy": policy, "scenario": "s", "condition": "ideal", "mean_tracking_error": err, "max_tracking_error": err,
            "min_vehicle_distance": 3.0, "collision_free": free, "smoothness": 0.0, "saturation": 0.0, "route_completion": route,
            "target_curvature": 0.9, "target_speed": 0.5}


def test_tracking_error_is_taken_over_completed_episodes_only():
    """A short episode that ended in a collision (small error so far) must not lower the tracking error."""
    rows = bm.aggregate([_episode("p", 0.01, False, 0.1), _episode("p", 0.5, True), _episode("p", 0.7, True)])
    (row,) = rows
    assert row["completed"] == 2 and row["mean_tracking_error"] == pytest.approx(0.6)
    assert row["collision_free"] == pytest.approx(2 / 3) and row["route_completion"] == pytest.approx(0.7)
    (none,) = bm.aggregate([_episode("q", 0.01, False, 0.2)])
    assert none["completed"] == 0 and none["mean_tracking_error"] != none["mean_tracking_error"]  # NaN
    md = bm.summary_markdown({"table": [none]})
    assert "n/a (0%, 20%)" in md


def test_a_subset_of_the_suite_and_null_in_json(tmp_path):
    rc = main(["benchmark", "--policy", "zero", "--suite", "tiny", "--scenario", "random N=2", "--episodes", "1",
               "--workers", "1", "--out", str(tmp_path)])
    assert rc == 0
    data = json.loads((tmp_path / "results.json").read_text())
    assert {e["scenario"] for e in data["episodes"]} == {"random N=2"}
    assert "NaN" not in (tmp_path / "results.json").read_text()
    with pytest.raises(ValueError, match="scenario 'papr' is not in suite 'tiny'"):
        bm.benchmark(["zero"], "tiny", scenarios=["papr"], progress=False)


def test_bad_arguments(capsys):
    assert main(["benchmark", "--policy", "pid", "--suite", "tiny", "--workers", "1"]) == 2
    assert "unknown policy 'pid'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown suite"):
        bm.benchmark(["expert"], "huge")


def test_the_stress_suite_builds_what_it_says():
    """Lane boxes sit on an outer follower's lane (inside it by 0.3-0.6 m, beyond R_v of the leader's path),
    with or without the narrow formation; the dense field has many more obstacles; the turn cells turn at
    every waypoint."""
    import math

    import numpy as np

    import fleet_env
    from fleet_env.leader import Route
    from fleet_env.world import Box

    cells = {c.label: c for c in bm.SUITES["stress"][0]}
    assert len(cells) == 5 and bm.SUITES["stress"][1] == ["ideal"]
    for label in ("lane boxes", "lane boxes, no narrow"):
        env = fleet_env.parallel_env(cells[label].scenario, scenario_options=cells[label].options)
        env.reset(seed=bm.BENCHMARK_SEED_BASE)
        sc = env.scenario
        assert (sc.narrow is None) == label.endswith("no narrow")
        reach = float(np.abs(sc.formations[sc.nominal][:, 1]).max())
        pts, _ = Route(sc.leader_start[:2], sc.route).sample(0.1)
        lane = [ob for ob in sc.scene.obstacles if isinstance(ob, Box)
                and reach - 0.7 < np.min(np.hypot(*(pts - np.asarray(ob.center)).T)) < reach - 0.2]
        assert lane, label
    dense, plain = (fleet_env.parallel_env("random", scenario_options=o) for o in (cells["dense field"].options, {"n_followers": 4}))
    counts = []
    for e in (dense, plain):
        e.reset(seed=bm.BENCHMARK_SEED_BASE)
        counts.append(len(e.scenario.scene.obstacles))
    assert counts[0] > 2 * counts[1]
    env = fleet_env.parallel_env("random", scenario_options=cells["tight turns"].options)
    env.reset(seed=bm.BENCHMARK_SEED_BASE)
    headings = [w.theta for w in env.scenario.route]
    assert len(headings) >= 5 and all(abs(b - a) > 1e-6 for a, b in zip(headings, headings[1:]))
    assert all(abs(math.remainder(b - a, 2 * math.pi)) <= math.pi / 3 + 1e-9 for a, b in zip(headings, headings[1:]))


def test_the_summary_states_whether_every_target_was_attainable():
    """The suite-wide claim of eq. (21)-(22): the worst episode's ratios, and FAILS when one exceeds 1."""
    eps = [_episode("p", 0.1, True), dict(_episode("p", 0.1, True), target_curvature=0.95)]
    md = bm.summary_markdown({"table": bm.aggregate(eps), "episodes": eps})
    assert "is 0.950 (bound 1: holds)" in md and "v_T / v_max 0.500 (bound 1: holds)" in md
    eps.append(dict(_episode("p", 0.1, True), target_curvature=1.3))
    assert "is 1.300 (bound 1: FAILS)" in bm.summary_markdown({"table": bm.aggregate(eps), "episodes": eps})


def test_run_episodes_plays_other_seeds_when_told():
    """``seed_base`` moves the episodes off the benchmark's seeds (a study on evaluation seeds): episode 0
    is then reset with that seed, another layout than the benchmark's episode 0."""
    from fleet_env.benchmark import BENCHMARK_SEED_BASE, run_episodes
    from fleet_env.seeds import EVAL_SEEDS
    from fleet_env.suites import SUITES

    cell = next(c for c in SUITES["tiny"][0] if c.label == "random N=2")
    (ours,) = run_episodes("expert", cell, "ideal", [0], seed_base=EVAL_SEEDS.start)
    (bench,) = run_episodes("expert", cell, "ideal", [0])
    assert ours["seed"] == EVAL_SEEDS.start and bench["seed"] == BENCHMARK_SEED_BASE
    assert ours["min_vehicle_distance"] != bench["min_vehicle_distance"]
