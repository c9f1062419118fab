"""pygame rendering of a FleetParallelEnv (imported lazily by ``env.render()``; only reads the env's state).

Draws road boundaries and obstacles, vehicle footprints with their heading, each follower's virtual target
as a white diamond ringed in the follower's colour (drawn on top, so a target under its vehicle still shows), the
leader's recorded trace, optionally the lidar rays, and a label with the time and the formation (``A -> B``
while it changes). Colours are those of the paper figures (:mod:`fleet_env.reproduce`: matplotlib's
tab:red for the leader, then tab:blue, tab:green, ... for the followers; obstacles 0.4 grey). The camera
is centred on the fleet; with ``pixels_per_meter=None`` (the default) it zooms to fit the vehicles and
their targets with a margin, easing between frames. ``rgb_array`` returns an (H, W, 3) uint8 array;
``human`` opens a window and keeps ``render_fps``.
"""

from __future__ import annotations

import numpy as np

from fleet_env import vehicle as vm
from fleet_env.world import Box, Circle

BACKGROUND = (245, 245, 240)
OBSTACLE = (102, 102, 102)  # matplotlib's "0.4", as in the figures
BOUNDARY = (40, 40, 40)
#: the figures' vehicle colours (matplotlib's tab: palette), vehicle i = VEHICLES[i % 7]: the leader first
VEHICLES = [(214, 39, 40), (31, 119, 180), (44, 160, 44), (255, 127, 14), (148, 103, 189), (140, 86, 75), (227, 119, 194)]
TRACE = (240, 170, 170)
RAY = (250, 200, 80)
TEXT = (20, 20, 20)
#: every colour drawn (a GIF's palette starts with them)
COLOURS = [BACKGROUND, OBSTACLE, BOUNDARY, TRACE, RAY, TEXT, (255, 255, 255), *VEHICLES]
#: fit zoom: the view holds the fleet and its targets with MARGIN metres around them, within ZOOM px/m
MARGIN, ZOOM = 6.0, (4.0, 40.0)


class Renderer:
    def __init__(self, mode: str, fps: int, width: int = 640, height: int = 480, pixels_per_meter: float | None = None, lidar: bool = False):
        try:
            import pygame
        except ImportError as exc:  # pragma: no cover - depends on the install
            raise ImportError("rendering needs pygame: pip install 'fleet-env[render]'") from exc
        self.pg = pygame
        self.mode, self.fps = mode, fps
        self.size = (int(width), int(height))
        self.fixed = None if pixels_per_meter is None else float(pixels_per_meter)
        self.ppm = self.fixed
        self.lidar = lidar
        pygame.font.init()
        self.font = pygame.font.Font(None, max(14, self.size[1] // 24))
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

    def _zoom(self, points: np.ndarray, centre: np.ndarray) -> float:
        """The scale [px/m] that fits ``points`` around ``centre`` (fixed when configured), eased: at most
        10 % nearer the fit per frame, so the view does not jump."""
        if self.fixed is not None:
            return self.fixed
        half = np.abs(points - centre).max(axis=0) + MARGIN
        fit = float(np.clip(min(self.size[0] / (2 * half[0]), self.size[1] / (2 * half[1])), *ZOOM))
        return fit if self.ppm is None else self.ppm * float(np.clip(fit / self.ppm, 1 / 1.1, 1.1))

    def draw(self, env):
        pg, surf = self.pg, self.surface
        world = env.world
        pose = world.pose
        fleet = np.concatenate([pose[:, :2], env.target_pose[:, :2]])
        centre = fleet.mean(axis=0)
        self.ppm = self._zoom(fleet, centre)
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
        for i, corners in enumerate(vm.footprints(pose, world.params)):
            pts = self._to_px(corners, centre)
            pg.draw.polygon(surf, VEHICLES[i % len(VEHICLES)], pts, 0)
            front = self._to_px([(corners[1] + corners[2]) / 2], centre)[0]
            mid = self._to_px([corners.mean(axis=0)], centre)[0]
            pg.draw.line(surf, (255, 255, 255), mid, front, 2)
        r = max(6.0, 0.6 * self.ppm)  # a target: a white diamond ringed in its follower's colour, its heading a tick
        for i, tp in enumerate(env.target_pose):
            (tx, ty), = self._to_px([tp[:2]], centre)
            colour = VEHICLES[(i + 1) % len(VEHICLES)]
            diamond = [(tx + r, ty), (tx, ty - r), (tx - r, ty), (tx, ty + r)]
            pg.draw.line(surf, TEXT, (tx, ty), (tx + 2.0 * r * np.cos(tp[2]), ty - 2.0 * r * np.sin(tp[2])), 3)
            pg.draw.polygon(surf, (255, 255, 255), diamond, 0)
            pg.draw.polygon(surf, colour, diamond, 3)
        surf.blit(self.font.render(self._label(env), True, TEXT, BACKGROUND), (8, 6))
        if self.mode == "human":
            self.window.blit(surf, (0, 0))
            pg.event.pump()
            pg.display.flip()
            self.clock.tick(self.fps)
            return None
        return np.transpose(pg.surfarray.array3d(surf), (1, 0, 2)).copy()

    @staticmethod
    def _label(env) -> str:
        leader = env.leader
        shape = leader.formation_name
        if leader.reconfiguring and leader.plan.sfr_target not in (None, shape):
            shape = f"{shape} -> {leader.plan.sfr_target}"
        return f"t = {env.step_count * env.dt:6.1f} s   formation: {shape}"

    def close(self) -> None:
        if self.window is not None:
            self.pg.display.quit()
            self.window = None
