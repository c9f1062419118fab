"""BC's labels with and without the expert's noise filter (``training.bc.NOISE_FILTER``), on one small mixture.

Protocol: BC (``training.bc.train_bc``, its defaults but for the data: ``--episodes`` expert episodes and
``--dagger`` DAgger rounds of ``--dagger-episodes`` per part, ``--epochs`` per round) on random N=1 under
the four conditions of the benchmark's suites (ideal, latency 0.3 s, packet loss 20 %, localisation 0.1 m),
once with labels from the filtering expert and once from the expert without its filter (the law on the
observation as received, the prediction over the broadcast's age kept). Each model and the filtering expert
(the benchmark's ``expert``) then drive ``--eval`` episodes per condition on evaluation seeds (500,000 on:
never trained on, not the benchmark's); the table gives the mean tracking error over collision-free
episodes and the ratio to the expert's. One core: the runs one after the other (~2 min each here).

    python benchmarks/bc_labels.py --out out/bc_labels
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

CELL = "random N=1"
CONDITIONS = ("", " | latency 0.3 s", " | packet loss 20 %", " | localisation 0.1 m")


def evaluate(part, policy_of, n: int) -> tuple[int, float]:
    """(collision-free episodes, their mean tracking error) of ``policy_of(venv)`` on ``n`` evaluation seeds."""
    import fleet_env
    from fleet_env.metrics import EpisodeRecorder
    from fleet_env.seeds import EVAL_SEEDS
    from fleet_env.vector import agent_infos

    venv = fleet_env.vector_env(n, autoreset=False, **part.kwargs)
    policy = policy_of(venv)
    obs, infos = venv.reset(seed=[EVAL_SEEDS[k] for k in range(n)])
    recs = [EpisodeRecorder(venv.copy_view(c)) for c in range(n)]
    for c, rec in enumerate(recs):
        rec.reset(agent_infos(infos, c, venv.possible_agents))
    live = np.ones(n, dtype=bool)
    while live.any():
        obs, _, _, _, infos = venv.step(policy.act(obs, infos))
        for c in np.flatnonzero(live).tolist():
            recs[c].record(agent_infos(infos, c, venv.possible_agents))
        live &= ~venv.done
    fleets = [r.summary()["fleet"] for r in recs]
    ok = [f["mean_tracking_error"] for f in fleets if f["collision_free"]]
    return len(ok), float(np.mean(ok)) if ok else float("nan")


def main() -> None:
    import torch

    from fleet_env.control.expert import ExpertPolicy
    from training import mixture
    from training.bc import train_bc
    from training.common import LearnedPolicy

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="out/bc_labels", help="folder for the two models (filtered/, observed/)")
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--dagger", type=int, default=2)
    ap.add_argument("--dagger-episodes", type=int, default=4)
    ap.add_argument("--epochs", type=int, default=12)
    ap.add_argument("--eval", type=int, default=12, help="evaluation episodes per condition")
    args = ap.parse_args()
    torch.set_num_threads(1)
    mix = "; ".join(CELL + c for c in CONDITIONS)
    parts = [mixture.parse(CELL + c)[0] for c in CONDITIONS]
    expert = {p.label: evaluate(p, lambda v: ExpertPolicy(v, "oracle"), args.eval) for p in parts}
    rows = {}
    for name, noise_filter in (("filtered", True), ("observed", False)):
        out = Path(args.out) / name
        train_bc(mix, args.episodes, out, args.epochs, args.dagger, args.dagger_episodes, progress=False, overwrite=True,
                 noise_filter=noise_filter)
        rows[name] = {p.label: evaluate(p, lambda v: LearnedPolicy(None, out), args.eval) for p in parts}
    print(f"BC on {CELL} under each condition; {args.eval} evaluation episodes per condition; mean tracking error "
          "over collision-free episodes [m] (collision-free / episodes), ratio to the expert's")
    print("| labels | " + " | ".join(c.strip(" |") or "ideal" for c in CONDITIONS) + " |")
    print("|---|" + "---|" * len(parts))
    print("| expert (filtering) | " + " | ".join(f"{e:.4f} ({k}/{args.eval})" for k, e in expert.values()) + " |")
    for name, row in rows.items():
        cells = [f"{e:.4f} ({k}/{args.eval}), {e / expert[label][1]:.2f}x" for label, (k, e) in row.items()]
        print(f"| BC, {name} labels | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
