"""Speed of the physics building blocks: kinematics, pymunk world step, lidar, targets. Prints figures.

Run: python benchmarks/physics_speed.py
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from fleet_env import formation as fm
from fleet_env import vehicle as vm
from fleet_env.sensors import Lidar, LidarConfig
from fleet_env.world import Box, Circle, Scene, World


def rate(fn, seconds: float = 1.0) -> float:
    fn()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fn()
        n += 1
    return n / (time.perf_counter() - t0)


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()  # (no options: --help, and unknown ones rejected)
    p = vm.VehicleParams()
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}")
    scene = Scene(obstacles=tuple(Box((20.0 + 10 * k, (-1) ** k * 6.0), (2.0, 2.0)) for k in range(8)) + (Circle((60.0, 0.0), 1.5),),
                  boundaries=Scene.boundary_polyline([(-20, -10), (200, -10)]) + Scene.boundary_polyline([(-20, 10), (200, 10)]))
    for n in (3, 7):
        pose = np.column_stack([-6.0 * np.arange(n), np.zeros(n), np.zeros(n)])
        v, g = np.full(n, 1.0), np.full(n, 0.01)
        print(f"N = {n} vehicles")
        print(f"  kinematics step        {rate(lambda: vm.step(pose, v, g, v, g, p)):10.0f} /s")
        world = World(scene, p)
        world.reset(pose)
        print(f"  world step (pymunk)    {rate(lambda: world.step(v, g)):10.0f} /s")
        lidar = Lidar(LidarConfig(n_beams=32, max_range=10.0))
        print(f"  lidar scan, 32 beams   {rate(lambda: lidar.scan(world.pose, p, world.geometry)):10.0f} /s")
        buf = fm.TrajectoryBuffer((0.0, 0.0, 0.0), prefill=40.0)
        for _ in range(200):
            buf.extend(0.05, 0.1)
        F = fm.line(n - 1, 5.0)
        print(f"  virtual targets        {rate(lambda: fm.virtual_targets(buf, 1.0, F)):10.0f} /s")


if __name__ == "__main__":
    main()
