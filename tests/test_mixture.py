"""The training mixture ``all`` covers every kind of layout and link the benchmark measures."""

import fleet_env
from fleet_env.suites import CONDITIONS, SUITES
from training import mixture


def test_the_all_mixture_covers_every_follower_count_fixed_layout_stress_kind_and_condition():
    parts = mixture.parse("all")
    labels = [p.label for p in parts]
    assert len(labels) == len(set(labels)) == 7 * 4 + 3 * 4 + 5
    counts = {fleet_env.parallel_env(**p.kwargs).max_num_agents for p in parts if p.scenario == "random"}
    assert counts == {1, 2, 3, 4, 5, 6}
    assert {p.scenario for p in parts} == {"paper", "random", "corridor", "slalom", "curves"}
    for cell in SUITES["stress"][0]:  # lane boxes with and without a narrow formation, dense fields, tight turns
        assert any(p.kwargs["scenario_options"] == cell.options and "conditions" not in p.kwargs for p in parts), cell.label
    for name, cond in CONDITIONS.items():
        if cond:
            assert sum(p.kwargs.get("conditions") == cond for p in parts) == 10, name  # standard's 7 + counts' 3


def test_a_recorded_mixture_label_parses_back_to_the_same_parts():
    parts = mixture.parse("all")
    again = mixture.parse(mixture.label(parts))  # (a stress label holds a comma: the label joins with ';')
    assert [(p.label, p.kwargs) for p in again] == [(p.label, p.kwargs) for p in parts]
    old = mixture.parse("paper,random N=2,random:3")  # the comma form still reads
    assert [p.label for p in old] == ["paper", "random N=2", "random:3"]


def test_one_cell_whose_label_holds_a_comma_is_one_part():
    (part,) = mixture.parse("lane boxes, no narrow")
    cell = next(c for c in SUITES["stress"][0] if c.label == "lane boxes, no narrow")
    assert part.label == cell.label and part.kwargs["scenario_options"] == cell.options


def test_a_suite_named_among_other_parts_stands_for_its_parts_and_a_repeated_part_plays_its_own_seeds():
    from training.bc import plan

    parts = mixture.parse("all; lane boxes, no narrow; random:2")
    base = mixture.parse("all")
    assert [(p.label, p.kwargs) for p in parts[:45]] == [(p.label, p.kwargs) for p in base]
    assert parts[45].label == "lane boxes, no narrow" and parts[45].kwargs == next(p for p in base if p.label == parts[45].label).kwargs
    assert parts[46].label == "random:2" and len(parts) == 47
    assert [p.label for p in mixture.parse(mixture.label(parts))] == [p.label for p in parts]
    assert [p.label for p in mixture.parse("standard, random:3")] == [c.label for c in SUITES["standard"][0]] + ["random:3"]
    seeds = {}
    for p, _, seed in plan(parts, 2, 0):
        seeds.setdefault(parts[p].label, []).append(seed)
    twice = seeds["lane boxes, no narrow"]
    assert len(twice) == 4 and len(set(twice)) == 4  # the cell's two parts, two episodes each, four layouts
