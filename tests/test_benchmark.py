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
    assert md[0].startswith("Mean tracking error") and md[2].startswith("| policy | paper | random N=2 |")
    full = md.index(next(line for line in md if line.startswith("| policy | scenario | condition | n |")))
    assert len(md) == full + 2 + 4 and "±" in md[full + 2]


def test_results_do_not_depend_on_the_number_of_workers():
    one = bm.benchmark(["expert", "random"], "tiny", episodes=2, workers=1, progress=False)
    two = bm.benchmark(["expert", "random"], "tiny", episodes=2, workers=2, progress=False)
    assert one["episodes"] == two["episodes"]
    assert one["table"] == two["table"]


def test_benchmark_seeds_are_disjoint_from_training_seeds():
    assert bm.BENCHMARK_SEED_BASE not in bm.TRAIN_SEEDS
    assert max(bm.TRAIN_SEEDS) < bm.BENCHMARK_SEED_BASE


def test_bad_arguments(capsys):
    assert main(["benchmark", "--policy", "pid", "--suite", "tiny", "--workers", "1"]) == 2
    assert "unknown policy 'pid'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown suite"):
        bm.benchmark(["expert"], "huge")
