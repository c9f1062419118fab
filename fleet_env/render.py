"""pygame rendering of a FleetParallelEnv (imported lazily by ``env.render()``; only reads the env's state).

Draws road boundaries and obstacles, vehicle footprints with their heading (leader red, followers blue),
the virtual targets, the leader's recorded trace, optionally the lidar rays, with a camera centred on the
fleet. ``rgb_array`` returns an (H, W, 3) uint8 array; ``human`` opens a window and keeps ``render_fps``.
"""

from __future__ import annotations

import numpy as np

from fleet_env import vehicle as vm
from fleet_env.world import Box, Circle

BACKGROUND = (245, 245, 240)
OBSTACLE = (90, 90, 90)
BOUNDARY = (40, 40, 40)
LEADER = (200, 40, 40)
FOLLOWER = (40, 90, 200)
TARGET = (20, 160, 60)
TRACE = (230, 150, 150)
RAY = (250, 200, 80)


class Renderer:
    def __init__(self, mode: str, fps: int, width: int = 640, height: int = 480, pixels_per_meter: float = 8.0, lidar: bool = False):
        try:
            import pygame
        except ImportError as exc:  # pragma: no cover - depends on the install
            raise ImportError("rendering needs pygame: pip install 'fleet-env[render]'") from exc
        self.pg = pygame
        self.mode, self.fps = mode, fps
        self.size = (int(width), int(height))
        self.ppm = float(pixels_per_meter)
        self.lidar = lidar
        self.window = None
        self.clock = None
        if mode == "human":
            pygame.display.init()
            self.window = pygame.display.set_mode(self.size)
            pygame.display.set_caption("fleet_env")
            self.clock = pygame.time.Clock()
        self.surface = pygame.Surface(self.size)

    def _to_px(self, pts, centre):
        pts = np.asarray(pts, dtype=float).reshape(-1, 2)
        x = (pts[:, 0] - centre[0]) * self.ppm + self.size[0] / 2
        y = self.size[1] / 2 - (pts[:, 1] - centre[1]) * self.ppm
        return [(float(a), float(b)) for a, b in zip(x, y)]

    def draw(self, env):
        pg, surf = self.pg, self.surface
        world = env.world
        pose = world.pose
        centre = pose[:, :2].mean(axis=0)
        surf.fill(BACKGROUND)
        for ob in env.scenario.scene.obstacles:
            if isinstance(ob, Circle):
                (cx, cy), = self._to_px([ob.center], centre)
                pg.draw.circle(surf, OBSTACLE, (cx, cy), max(1, int(ob.radius * self.ppm)))
            else:
                verts = ob.vertices() if isinstance(ob, Box) else np.asarray(ob.vertices)
                pg.draw.polygon(surf, OBSTACLE, self._to_px(verts, centre))
        for seg in env.scenario.scene.boundaries:
            pg.draw.line(surf, BOUNDARY, *self._to_px([seg.a, seg.b], centre), max(1, int(2 * seg.radius * self.ppm)))
        # the leader's recorded trace (what the targets are placed on)
        buf = env.leader.buffer
        s = np.linspace(max(buf.s_tail, buf.s_head - buf.keep), buf.s_head, 60)
        trace, _ = buf.query(s)
        if len(trace) > 1:
            pg.draw.lines(surf, TRACE, False, self._to_px(trace[:, :2], centre), 2)
        if self.lidar:
            origins, dirs = env.lidar.rays(pose[1:], world.params)
            ranges = env.lidar.scan(pose, world.params, world.geometry, None, sensors=np.arange(1, len(pose)))
            for o, dd, rr in zip(origins, dirs, ranges):
                for d, r in zip(dd, rr):
                    pg.draw.line(surf, RAY, *self._to_px([o, o + r * d], centre), 1)
        for tp in env.target_pose:
            (tx, ty), = self._to_px([tp[:2]], centre)
            pg.draw.circle(surf, TARGET, (tx, ty), 4, 2)
            hx, hy = tx + 10 * np.cos(tp[2]), ty - 10 * np.sin(tp[2])
            pg.draw.line(surf, TARGET, (tx, ty), (hx, hy), 2)
        for i, corners in enumerate(vm.footprints(pose, world.params)):
            color = LEADER if i == 0 else FOLLOWER
            pts = self._to_px(corners, centre)
            pg.draw.polygon(surf, color, pts, 0)
            front = self._to_px([(corners[1] + corners[2]) / 2], centre)[0]
            mid = self._to_px([corners.mean(axis=0)], centre)[0]
            pg.draw.line(surf, (255, 255, 255), mid, front, 2)
        if self.mode == "human":
            self.window.blit(surf, (0, 0))
            pg.event.pump()
            pg.display.flip()
            self.clock.tick(self.fps)
            return None
        return np.transpose(pg.surfarray.array3d(surf), (1, 0, 2)).copy()

    def close(self) -> None:
        if self.window is not None:
            self.pg.display.quit()
            self.window = None
