"""Benchmark follower policies over a fixed, held-out suite of scenarios and conditions.

``fleet-env benchmark --policy NAME [--policy NAME ...] [--suite standard] [--episodes N] [--workers K] [--out DIR]``

Suites (:data:`SUITES`, :mod:`fleet_env.suites`): ``standard``, ``stress`` and ``tiny`` (a smoke test).

Seeds: episode ``k`` of every cell is reset with ``BENCHMARK_SEED_BASE + k``. Training must draw its seeds
from :data:`TRAIN_SEEDS` (0-499,999) and evaluate during training on :data:`EVAL_SEEDS` (500,000-999,999),
so the benchmark's ``random`` layouts (and its noise) are never trained or selected on. The fixed layouts
(``paper``, ``corridor``, ``slalom``, ``curves``) ignore the seed: under the ideal condition their benchmark
episodes are the same as any training episode on them.

The episodes of a cell are played together in a :func:`fleet_env.vector_env` (the policy acts on the
whole batch), split into ``--workers`` processes; every episode is seeded on its own (copy j of a vector
env is the env reset with its seed, and the policy is reset with every copy's seed), so the results do
not depend on the number of workers. Outputs in ``DIR``: ``results.json`` (every episode and
the aggregates), ``results.csv`` and ``results.md`` (per policy x scenario x condition: mean and 95 %
interval of the metrics of :mod:`fleet_env.metrics`, Student t over episodes).
"""

from __future__ import annotations

import csv
import io
import json
import math
import sys
from pathlib import Path

import numpy as np

from fleet_env._files import output_folder, write_atomic
from fleet_env._progress import run_tasks
from fleet_env.metrics import json_ready
from fleet_env.seeds import BENCHMARK_SEED_BASE, EVAL_SEEDS, TRAIN_SEEDS  # noqa: F401  (part of this module's API)
from fleet_env.suites import CONDITIONS, SUITES, Cell  # noqa: F401  (part of this module's API)

METRICS = ("mean_tracking_error", "max_tracking_error", "min_vehicle_distance", "collision_free", "smoothness", "saturation", "route_completion",
           "target_curvature", "target_speed")


def run_episodes(policy: str, cell: Cell, condition: str, episodes: list[int], seed_base: int = BENCHMARK_SEED_BASE) -> list[dict]:
    """Seeded episodes ``episodes`` of one cell, played together in a vector env (copy j: episode
    ``episodes[j]``, seed ``seed_base + episodes[j]``, as one env reset with that seed; the benchmark's
    seeds by default, ``EVAL_SEEDS.start`` for a study that must not look at them); returns each
    episode's fleet metrics."""
    import fleet_env
    from fleet_env.metrics import EpisodeRecorder
    from fleet_env.rollout import make_policy
    from fleet_env.vector import agent_infos

    kwargs = {"scenario_options": dict(cell.options), "conditions": dict(CONDITIONS[condition])}
    if cell.max_steps:
        kwargs["max_steps"] = cell.max_steps
    seeds = [seed_base + k for k in episodes]
    venv = fleet_env.vector_env(len(seeds), cell.scenario, autoreset=False, **kwargs)
    pol = make_policy(policy, venv)
    obs, infos = venv.reset(seed=seeds)
    pol.reset(seed=seeds)  # one seed per copy (the random policy draws each copy's actions from its own)
    views = [venv.copy_view(c) for c in range(len(seeds))]
    recs = [EpisodeRecorder(v) for v in views]
    for c, rec in enumerate(recs):
        rec.reset(agent_infos(infos, c, venv.possible_agents))
    live = np.ones(len(seeds), dtype=bool)
    while live.any():
        obs, rewards, _, _, infos = venv.step(pol.act(obs, infos))
        for c in np.flatnonzero(live).tolist():
            rec_rewards = dict(zip(venv.possible_agents, rewards[c].tolist()))
            recs[c].record(agent_infos(infos, c, venv.possible_agents), rec_rewards)
        live &= ~venv.done
    out = []
    for k, seed, rec in zip(episodes, seeds, recs):
        fleet = rec.summary()["fleet"]
        row = {m: float(fleet[m]) for m in METRICS}
        row.update(policy=policy, scenario=cell.label, condition=condition, episode=k, seed=seed, steps=fleet["steps"])
        out.append(row)
    return out


def _task(args):
    if ":" in args[0]:  # a trained network: one torch thread per worker process (they run side by side)
        import torch

        torch.set_num_threads(1)
    return run_episodes(*args)


def _interval(values) -> tuple[float, float]:
    from scipy.stats import t

    x = np.asarray(values, dtype=float)
    if len(x) < 2:
        return float(x.mean()), math.nan
    return float(x.mean()), float(t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))


#: Metrics of the way a follower drives, averaged over completed (collision-free, run to the horizon)
#: episodes only: a short episode that ended in a collision must not show a small tracking error.
COMPLETED_ONLY = ("mean_tracking_error", "max_tracking_error", "smoothness", "saturation")


def aggregate(episodes: list[dict]) -> list[dict]:
    """Per policy x scenario x condition: ``episodes``, ``completed`` (collision-free episodes), the
    COMPLETED_ONLY metrics over those (NaN when there is none) and the others over every episode, each
    with its 95 % interval (``_ci95``)."""
    rows = {}
    for e in episodes:
        rows.setdefault((e["policy"], e["scenario"], e["condition"]), []).append(e)
    out = []
    for (policy, scenario, condition), eps in rows.items():
        done = [e for e in eps if e["collision_free"]]
        row = {"policy": policy, "scenario": scenario, "condition": condition, "episodes": len(eps), "completed": len(done)}
        for m in METRICS:
            pool = done if m in COMPLETED_ONLY else eps
            row[m], row[m + "_ci95"] = _interval([e[m] for e in pool]) if pool else (math.nan, math.nan)
        out.append(row)
    return out


def select_cells(suite: str, scenarios=None) -> list[Cell]:
    """The cells of ``suite``, or those among them whose label or scenario name is in ``scenarios``."""
    cells = SUITES[suite][0]
    if not scenarios:
        return list(cells)
    # the training mixtures' spelling too: "random:2" for the cell "random N=2"
    scenarios = [f"{s.partition(':')[0]} N={s.partition(':')[2]}" if ":" in s else s for s in scenarios]
    known = {c.label for c in cells} | {c.scenario for c in cells}
    bad = [s for s in scenarios if s not in known]
    if bad:
        raise ValueError(f"scenario {bad[0]!r} is not in suite {suite!r}; valid: {sorted(known)}")
    return [c for c in cells if c.label in scenarios or c.scenario in scenarios]


def benchmark(policies, suite: str = "standard", episodes: int = 3, workers: int = 1, progress=True, scenarios=None) -> dict:
    """Every policy on every cell of ``suite`` (or the cells named in ``scenarios``) x condition, ``episodes``
    seeded episodes each."""
    if suite not in SUITES:
        raise ValueError(f"unknown suite {suite!r}; valid suites: {sorted(SUITES)}")
    from fleet_env.rollout import make_policy, policy_names

    known = policy_names()
    families = [n.partition(":")[0] for n in known if n.endswith(":PATH")]
    bad = [p for p in policies if p not in known and not (p.partition(":")[0] in families and p.partition(":")[2])]
    if bad:
        raise ValueError(f"unknown policy {bad[0]!r}; valid policies: {known}")
    for p in policies:
        if p.partition(":")[0] in ("bc", "ppo"):  # a missing, pickled or broken model is refused before any work
            try:
                make_policy(p, None)
            except ValueError as exc:
                raise ValueError(f"policy {p!r}: {exc}") from None
    missing = [p for p in policies if p.partition(":")[0] == "rllib" and not Path(p.partition(":")[2]).exists()]
    if missing:
        raise ValueError(f"no RLlib run for policy {missing[0]!r}")
    if episodes < 1 or workers < 1:
        raise ValueError("episodes and workers must be >= 1")
    cells, conditions = select_cells(suite, scenarios), SUITES[suite][1]
    # each cell's episodes in ``workers`` chunks (one vector env each), so every worker has a share of each cell
    chunks = [c.tolist() for c in np.array_split(np.arange(episodes), min(workers, episodes))]
    tasks = [(p, cell, cond, chunk) for p in policies for cell in cells for cond in conditions for chunk in chunks]
    results = [row for rows in run_tasks(_task, tasks, workers, "benchmark", progress) for row in rows]
    return {"suite": suite, "episodes_per_cell": episodes, "seed_base": BENCHMARK_SEED_BASE, "episodes": results,
            "table": aggregate(results)}


SHOWN = ("mean_tracking_error", "max_tracking_error", "min_vehicle_distance", "collision_free", "route_completion")


def markdown(result: dict) -> str:
    head = ["policy", "scenario", "condition", "n", "completed"] + list(SHOWN)
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in result["table"]:
        cells = [r["policy"], r["scenario"], r["condition"], str(r["episodes"]), str(r["completed"])]
        for m in SHOWN:
            ci = r[m + "_ci95"]
            cells.append(_fmt(r[m], ".3f") + ("" if math.isnan(ci) else f" ± {ci:.3f}"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _fmt(x: float, spec: str = ".2f") -> str:
    return "n/a" if math.isnan(x) else format(x, spec)


def summary_markdown(result: dict) -> str:
    """Compact tables: per policy x scenario under the first condition, and per policy x condition over the
    scenarios, each cell ``tracking error [m] over completed episodes (collision-free share, route
    completion)``; and, when the expert was run, every policy's tracking error relative to the expert's."""
    table = result["table"]
    policies = list(dict.fromkeys(r["policy"] for r in table))
    scenarios = list(dict.fromkeys(r["scenario"] for r in table))
    conditions = list(dict.fromkeys(r["condition"] for r in table))
    get = {(r["policy"], r["scenario"], r["condition"]): r for r in table}

    def err(rows):
        vals = [r["mean_tracking_error"] for r in rows if r["completed"]]
        return float(np.mean(vals)) if vals else math.nan

    def cell(rows):
        ok = np.sum([r["completed"] for r in rows]) / np.sum([r["episodes"] for r in rows])
        route = np.mean([r["route_completion"] for r in rows])
        partial = "*" if any(not r["completed"] for r in rows) and any(r["completed"] for r in rows) else ""
        return f"{_fmt(err(rows))}{partial} ({ok:.0%}, {route:.0%})"

    lines = [f"Tracking error [m] over completed episodes (collision-free episodes, route completion), condition {conditions[0]}:", "",
             "| policy | " + " | ".join(scenarios) + " |", "|---|" + "---|" * len(scenarios)]
    for p in policies:
        lines.append(f"| {p} | " + " | ".join(cell([get[(p, sc, conditions[0])]]) for sc in scenarios) + " |")
    if len(conditions) > 1:
        lines += ["", "Over the scenarios, per condition (* = averaged over the scenarios with a completed episode):", "",
                  "| policy | " + " | ".join(conditions) + " |", "|---|" + "---|" * len(conditions)]
        for p in policies:
            lines.append(f"| {p} | " + " | ".join(cell([get[(p, sc, c)] for sc in scenarios]) for c in conditions) + " |")
    if "expert" in policies and len(policies) > 1:
        lines += ["", f"Tracking error relative to the expert's (completed episodes), condition {conditions[0]}:", "",
                  "| policy | " + " | ".join(scenarios) + " | mean |", "|---|" + "---|" * (len(scenarios) + 1)]
        for p in policies:
            if p == "expert":
                continue
            ratios = [err([get[(p, sc, conditions[0])]]) / err([get[("expert", sc, conditions[0])]]) for sc in scenarios]
            mean = float(np.mean(ratios)) if not any(math.isnan(r) for r in ratios) else math.nan
            lines.append(f"| {p} | " + " | ".join(_fmt(r, ".2f") + ("" if math.isnan(r) else "x") for r in ratios)
                         + f" | {_fmt(mean)}{'' if math.isnan(mean) else 'x'} |")
    eps = result.get("episodes", [])
    if eps and "target_curvature" in eps[0]:
        curv, speed = max(e["target_curvature"] for e in eps), max(e["target_speed"] for e in eps)
        lines += ["", f"Targets attainable over all {len(eps)} episodes (eq. (21)-(22), the leader's limits with their steering margin): "
                  f"the largest r_c_min |omega_T| / v_T of any target with v_T >= 0.1 m/s is {curv:.3f} (bound 1: "
                  f"{'holds' if curv <= 1.01 else 'FAILS'}), the largest v_T / v_max {speed:.3f} (bound 1: {'holds' if speed <= 1.0 else 'FAILS'})."]
    return "\n".join(lines) + "\n"


def write(result: dict, out: str | Path) -> list[Path]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "results.json", json.dumps(json_ready(result), indent=1, allow_nan=False))
    table = io.StringIO(newline="")
    writer = csv.DictWriter(table, fieldnames=list(result["table"][0]))
    writer.writeheader()
    writer.writerows(result["table"])
    write_atomic(out / "results.csv", table.getvalue())
    write_atomic(out / "results.md", summary_markdown(result) + "\nEvery cell (mean ± 95 % interval over episodes; tracking error over completed episodes; smoothness and saturation are in results.csv and results.json):\n\n" + markdown(result))
    return [out / "results.json", out / "results.csv", out / "results.md"]


def main(args) -> int:
    try:
        output_folder(args.out)  # before any work
        result = benchmark(args.policy or ["expert"], args.suite, args.episodes, args.workers, scenarios=args.scenario)
    except ValueError as exc:
        print(f"fleet-env benchmark: {exc}", file=sys.stderr)
        return 2
    for path in write(result, args.out):
        print(f"wrote {path}")
    print(summary_markdown(result))
    return 0
