"""Learning curves of the committed runs: ``python -m training.plot [--models models] [--curves DIR ...] [--out docs/learning_curves.png]``.

PPO runs whose evaluations record tracking errors (the models' own runs and the ``--curves`` run folders, such
as a second training seed): the mean tracking error of the follower-episodes without a contact and the share
of evaluation episodes without one, on evaluation seeds (one episode per mixture part), against transitions. PPO runs: mean episode return per follower (from ``monitor.csv``, smoothed over 200 follower-episodes; the
mixture's scenarios have different lengths, so this mixes them) and the mean return of the evaluations
(``evaluations.npz``: the same episodes on evaluation seeds every time; both in the run folder's latest
``runs/K``, or at its top for models saved before run folders) against transitions; BC:
regression loss per epoch, DAgger rounds after one another.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np


def _logs(run: Path) -> Path:
    """Where a run folder's training logs are: the latest ``runs/K`` of ``fleet-env train ppo``, else the
    folder itself (models saved before run folders kept ``monitor.csv`` and ``eval/`` at the top)."""
    runs = sorted((p for p in (run / "runs").glob("*") if p.name.isdigit()), key=lambda p: int(p.name)) if run.is_dir() else []
    return runs[-1] if runs else run


def _curve(axes, run: Path) -> None:
    """A PPO run's evaluations with tracking errors (``evaluations.npz``'s ``tracking_error``, ``collided``
    and ``copy``): the mean tracking error of the follower-episodes without a contact, and the share of
    evaluation episodes (env copies) without a contact, against transitions."""
    path = _logs(run) / "evaluations.npz"
    if not path.exists():
        return
    ev = np.load(path)
    if "tracking_error" not in ev.files:
        return
    cfg = _logs(run) / "config.json"
    seed = json.loads(cfg.read_text()).get("args", {}).get("seed", "?") if cfg.exists() else "?"
    keep = ~np.isnan(ev["tracking_error"]).all(axis=1)  # (evaluations of a resumed run made before they were recorded)
    x = ev["timesteps"][keep]
    err, hit, copy = ev["tracking_error"][keep], ev["collided"][keep], ev["copy"][keep]
    clean = [float(e[~h].mean()) if (~h).any() else np.nan for e, h in zip(err, hit)]
    free = [1.0 - len(set(c[h].tolist())) / len(set(c.tolist())) for c, h in zip(copy, hit)]
    label = f"{run.name} (seed {seed})"
    axes[0].plot(x, clean, "o-", label=label)
    axes[1].plot(x, free, "o-", label=label)


#: The four panels' (x label, y label, title), left to right.
_PANELS = (
    ("transitions", "episode return (per follower)", "PPO"),
    ("epoch", "MSE to the expert's action", "Behaviour cloning (DAgger rounds follow)"),
    ("transitions", "mean tracking error [m], contact-free follower-episodes", "PPO: tracking error on evaluation seeds"),
    ("transitions", "collision-free share of the evaluation episodes", "PPO: collision-free"),
)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", default="models")
    ap.add_argument("--curves", nargs="*", default=[], help="more PPO run folders whose evaluations to draw (a second seed)")
    ap.add_argument("--out", default="docs/learning_curves.png")
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(20, 4))
    for run in sorted(Path(args.models).iterdir()) + [Path(c) for c in args.curves]:
        _curve(axes[2:], run)
    for run in sorted(Path(args.models).iterdir()):
        logs = _logs(run)
        mon = logs / "monitor.csv"
        if mon.exists():
            rows = list(csv.DictReader(line for line in open(mon) if not line.startswith("#")))
            r = np.array([float(x["r"]) for x in rows])
            steps = np.cumsum([float(x["l"]) for x in rows])
            k = 200
            if len(r) >= k:
                smooth = np.convolve(r, np.ones(k) / k, mode="valid")
                # monitor rows are per follower row; transitions are summed over the rows that ended
                axes[0].plot(steps[k - 1 :], smooth, label=f"{run.name} (training)")
            ev = logs / "evaluations.npz" if (logs / "evaluations.npz").exists() else logs / "eval" / "evaluations.npz"
            if ev.exists():
                d = np.load(ev)
                axes[0].plot(d["timesteps"], d["results"].mean(axis=1), "o--", label=f"{run.name} (evaluation seeds)")
        cfg = run / "config.json"
        if cfg.exists():
            c = json.loads(cfg.read_text())
            if c.get("algo") == "bc":
                for i, losses in enumerate(c["losses"]):
                    axes[1].semilogy(np.arange(1, len(losses) + 1) + i * len(losses), losses, label=f"{run.name} round {i}")
    for ax, (xlabel, ylabel, title) in zip(axes, _PANELS):
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.legend(fontsize=7)
    axes[2].set_yscale("log")
    axes[3].set_ylim(-0.05, 1.05)
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
