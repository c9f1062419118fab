"""BC's labels with and without the expert's noise filter (``training.bc.NOISE_FILTER``), on one small mixture.

Protocol: BC (``training.bc.train_bc``, its defaults but for the data: ``--episodes`` expert episodes and
``--dagger`` DAgger rounds of ``--dagger-episodes`` per part, ``--epochs`` per round) on random N=1 under
the four conditions of the benchmark's suites (ideal, latency 0.3 s, packet loss 20 %, localisation 0.1 m),
once with labels from the filtering expert and once from the expert without its filter (the law on the
observation as received, the prediction over the broadcast's age kept). Each model and the filtering expert
(the benchmark's ``expert``) then drive ``--eval`` episodes per condition on evaluation seeds (500,000 on:
never trained on, not the benchmark's); the table gives the mean tracking error over collision-free
episodes and the ratio to the expert's. One core: the runs one after the other (~6 min in all here).

    python benchmarks/bc_labels.py --out out/bc_labels
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

CELL = "random N=1"  # the counts suite's cell
CONDITIONS = ("ideal", "latency 0.3 s", "packet loss 20 %", "localisation 0.1 m")


def evaluate(policy: str, cell, n: int) -> dict:
    """Per condition: (collision-free episodes, their mean tracking error) of ``policy`` on ``n`` episodes
    on evaluation seeds (``fleet_env.benchmark.run_episodes``, the benchmark's own episode loop)."""
    from fleet_env.benchmark import run_episodes
    from fleet_env.seeds import EVAL_SEEDS

    out = {}
    for condition in CONDITIONS:
        rows = run_episodes(policy, cell, condition, list(range(n)), seed_base=EVAL_SEEDS.start)
        ok = [r["mean_tracking_error"] for r in rows if r["collision_free"]]
        out[condition] = (len(ok), float(np.mean(ok)) if ok else float("nan"))
    return out


def main() -> None:
    import torch

    from fleet_env.suites import SUITES
    from training.bc import train_bc

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="out/bc_labels", help="folder for the two models (filtered/, observed/)")
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--dagger", type=int, default=2)
    ap.add_argument("--dagger-episodes", type=int, default=4)
    ap.add_argument("--epochs", type=int, default=12)
    ap.add_argument("--eval", type=int, default=12, help="evaluation episodes per condition")
    args = ap.parse_args()
    torch.set_num_threads(1)
    cell = next(c for c in SUITES["counts"][0] if c.label == CELL)
    mix = "; ".join(CELL if c == "ideal" else f"{CELL} | {c}" for c in CONDITIONS)
    expert = evaluate("expert", cell, args.eval)
    rows = {}
    for name, noise_filter in (("filtered", True), ("observed", False)):
        out = Path(args.out) / name
        train_bc(mix, args.episodes, out, args.epochs, args.dagger, args.dagger_episodes, progress=False, overwrite=True,
                 noise_filter=noise_filter)
        rows[name] = evaluate(f"bc:{out}", cell, args.eval)
    print(f"BC on {CELL} under each condition; {args.eval} evaluation episodes per condition; mean tracking error "
          "over collision-free episodes [m] (collision-free / episodes), ratio to the expert's")
    print("| labels | " + " | ".join(CONDITIONS) + " |")
    print("|---|" + "---|" * len(CONDITIONS))
    print("| expert (filtering) | " + " | ".join(f"{e:.4f} ({k}/{args.eval})" for k, e in expert.values()) + " |")
    for name, row in rows.items():
        cells = [f"{e:.4f} ({k}/{args.eval}), {e / expert[c][1]:.2f}x" for c, (k, e) in row.items()]
        print(f"| BC, {name} labels | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
