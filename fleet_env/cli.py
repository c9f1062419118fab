"""The ``fleet-env`` command line."""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from fleet_env._version import __version__


def _paper_numbers(seconds: float) -> int:
    """Drive the vehicle model and the SFR on the paper's numbers (Sec. VI) and print them."""
    from fleet_env import formation as fm
    from fleet_env import vehicle as vm

    p = vm.VehicleParams()
    print(f"fleet-env {__version__}: paper numbers (Vilca, Adouane, Mezouar, IEEE T-ITS 2018)")
    print(f"vehicle: l_b={p.wheelbase} m  v_max={p.v_max} m/s  r_c_min={p.r_c_min} m  "
          f"gamma_max={math.degrees(p.gamma_max):.2f} deg  R_v={p.enclosing_radius:.3f} m  T_s={vm.T_S} s")
    print("reconfiguration matrix, eq. (31):", fm.PAPER_A.tolist())
    for name, a, b in [("triangle -> line", fm.PAPER_TRIANGLE, fm.PAPER_LINE), ("line -> triangle", fm.PAPER_LINE, fm.PAPER_TRIANGLE)]:
        c = fm.certify(fm.PAPER_A, a, b, d_min=2.0)
        print(f"  {name}: min inter-target distance {c.min_distance:.2f} m at t={c.time:.1f} s, "
              f"max |f'| {c.max_rate:.3f} m/s, settles (5 %) in {c.settling_time:.1f} s, safe={c.safe}")
    lim = fm.leader_limits([fm.PAPER_TRIANGLE, fm.PAPER_LINE], p.v_max, p.r_c_min)
    print(f"leader limits (l_m={lim.l_m} m): v_L_max={lim.v_max:.3f} m/s (corrected eq. 29), "
          f"r_cL_min={lim.r_c_min:.2f} m (eq. 30)")

    # The leader drives at its bound: straight, then a turn at r_cL_min, while the SFR turns the triangle into
    # a line. The followers' targets are printed every second (they are set-points; no follower yet).
    buf = fm.TrajectoryBuffer((0.0, 0.0, 0.0), prefill=20.0)
    sfr = fm.Reconfiguration(fm.PAPER_A, fm.PAPER_TRIANGLE, fm.PAPER_LINE)
    leader = np.zeros((1, 3))
    v_L = lim.v_max
    gamma_turn = math.atan(p.wheelbase / lim.r_c_min)
    print(f"\n{'t [s]':>6} {'leader x,y':>16} {'target 1 x,y':>16} {'target 2 x,y':>16} {'|v_T| max':>9} {'d_12 [m]':>8}")
    worst_speed, closest = 0.0, math.inf
    steps = int(round(seconds / vm.T_S))
    for k in range(steps + 1):
        t = k * vm.T_S
        gamma = gamma_turn if 10.0 <= t < 20.0 else 0.0
        tg = fm.virtual_targets(buf, v_L, sfr.formation, sfr.rate)
        speed = float(np.linalg.norm(tg.velocity, axis=1).max())
        d12 = float(np.linalg.norm(tg.pose[0, :2] - tg.pose[1, :2]))
        worst_speed, closest = max(worst_speed, speed), min(closest, d12)
        if k % 10 == 0:
            print(f"{t:6.1f} {leader[0, 0]:7.2f},{leader[0, 1]:7.2f} {tg.pose[0, 0]:7.2f},{tg.pose[0, 1]:7.2f} "
                  f"{tg.pose[1, 0]:7.2f},{tg.pose[1, 1]:7.2f} {speed:9.3f} {d12:8.2f}")
        if k == steps:
            break
        leader, v, g = vm.step(leader, [v_L], [gamma], [v_L], [gamma], p, vm.T_S)
        buf.extend(float(vm.curvature(g[0], p.wheelbase)), float(v[0]) * vm.T_S)
        sfr.step(vm.T_S)
    print(f"\nlargest target speed {worst_speed:.3f} m/s (v_max {p.v_max}), closest targets {closest:.2f} m "
          f"(d_T_min 2.0), formation now {sfr.formation.round(3).tolist()}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fleet-env", description=__doc__)
    parser.add_argument("--version", action="version", version=f"fleet-env {__version__}")
    sub = parser.add_subparsers(dest="command")
    demo = sub.add_parser("demo", help="print the paper's numbers computed by the library")
    demo.add_argument("--seconds", type=float, default=30.0, help="simulated time [s] (default 30)")
    args = parser.parse_args(argv)
    if args.command == "demo":
        if not (math.isfinite(args.seconds) and args.seconds > 0):
            parser.error("--seconds must be positive")
        return _paper_numbers(args.seconds)
    parser.print_help()
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
