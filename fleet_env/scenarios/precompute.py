"""Design the reconfiguration matrices of every discrete formation draw of the ``random`` scenario ahead
of time, so that a reset never waits for ``fleet_env.formation.design`` (seconds for six followers).

Run: python -m fleet_env.scenarios.precompute [--workers K]   (writes random_matrices.json beside this file)
The table is data: ``design`` is deterministic, so regenerating it gives the same matrices.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor

from fleet_env.scenarios import random as rnd


def keys() -> list[str]:
    out = []
    for n in range(1, 7):
        for shape in ("triangle", "echelon", "diamond"):
            for spacing in rnd._SPACINGS:
                for lateral in rnd._LATERALS:
                    for side in (("left", "right") if shape == "echelon" else ("-",)):
                        out.append(rnd.formation_key(shape, n, spacing, lateral, side))
    return out


def _one(key: str):
    shape, n, spacing, lateral, side = key.split("|")
    F, narrow = rnd.formation_params(shape, int(n), float(spacing), float(lateral), side)
    pair = rnd.design_pair(F, narrow)
    return key, None if pair is None else [pair[0].tolist(), pair[1].tolist()]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    with ProcessPoolExecutor(args.workers) as pool:
        table = dict(pool.map(_one, keys()))
    rnd._TABLE.write_text(json.dumps(dict(sorted(table.items())), indent=1))
    print(f"wrote {rnd._TABLE}: {sum(v is not None for v in table.values())} feasible of {len(table)}")


if __name__ == "__main__":
    main()
