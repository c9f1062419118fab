"""The paper's expert follower: Lyapunov target reaching (SPEC 5) + elliptic limit-cycle avoidance (SPEC 6).

``ExpertPolicy(env, perception="oracle" | "lidar")`` has the interface every policy of this project has:
``reset(seed=None)`` and ``act(observations, infos=None) -> {agent: action}`` in the env's normalised action
space. Everything is computed in each follower's own frame from its observation:

* target reaching from (e_x, e_y, e_theta, v_T, omega_T);
* anticipatory avoidance: an obstacle counts once it cuts the polyline follower -> target -> the target's
  previewed path (the observation's ``target_path``), with the selector's release hysteresis
  (:class:`fleet_env.control.limit_cycle.AvoidanceSelector`);
* obstacles: ``"oracle"`` reads the true enclosing ellipses from ``infos[agent]["privileged"]``;
  ``"lidar"`` uses only the observation: it clusters the scan, drops the points on the observed
  neighbours, and fits ellipses (SPEC 6's substitute). Its avoidance memory is carried between steps by
  dead reckoning with the follower's own (v, gamma) and the shared kinematics (:func:`fleet_env.vehicle.arc_pose`).
"""

from __future__ import annotations

import math

import numpy as np

from fleet_env import vehicle as vm
from fleet_env.control.ellipses import ellipses_from_scan, inflate
from fleet_env.control.limit_cycle import AvoidanceSelector, avoidance_command
from fleet_env.control.lyapunov import errors_from_frame, lyapunov_control

_MATCH_RADIUS = 1.5  # [m] a lidar ellipse within this of a remembered one is the same obstacle


def _unwrapped(env):
    while not hasattr(env, "observation_layout") and hasattr(env, "env"):
        env = env.env
    if not hasattr(env, "observation_layout"):
        raise ValueError("ExpertPolicy needs a fleet_env environment (one with observation_layout)")
    return env


class ExpertPolicy:
    """Expert followers for a :class:`fleet_env.parallel.FleetParallelEnv` (or a wrapper of one)."""

    def __init__(self, env, perception: str = "oracle"):
        if perception not in ("oracle", "lidar"):
            raise ValueError(f"perception must be 'oracle' or 'lidar', got {perception!r}")
        self.env = _unwrapped(env)
        self.perception = perception
        self.layout = self.env.observation_layout
        self.params: vm.VehicleParams = self.env.params
        ctrl = self.env.config.control
        self.gains, self.lc = ctrl.gains, ctrl.limit_cycle
        self.bearings = self.env.lidar.bearings
        self.lidar_cfg = self.env.config.observation.lidar
        self.agents = list(self.env.possible_agents)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Forget the avoidance memory (the expert draws no random numbers; ``seed`` is accepted for the
        common policy interface)."""
        self.selectors = {a: AvoidanceSelector(self.lc) for a in self.agents}
        self._tracks: dict[str, list[tuple[int, np.ndarray]]] = {a: [] for a in self.agents}
        self._next_id = {a: 0 for a in self.agents}

    def _split(self, obs: np.ndarray):
        L = self.layout
        col = lambda name: obs[:, L[name]][:, 0].astype(float)  # noqa: E731
        return {name: col(name) for name in ("e_x", "e_y", "sin_e_theta", "cos_e_theta", "target_speed", "target_yaw_rate", "speed", "steering")}

    def act(self, observations: dict, infos: dict | None = None) -> dict:
        agents = [a for a in self.agents if a in observations]
        if not agents:
            return {}
        if self.perception == "oracle" and infos is None:
            raise ValueError("ExpertPolicy(perception='oracle') needs the env's infos (privileged obstacle ellipses)")
        obs = np.stack([np.asarray(observations[a]) for a in agents])
        f = self._split(obs)
        err = errors_from_frame(f["e_x"], f["e_y"], np.arctan2(f["sin_e_theta"], f["cos_e_theta"]))
        v, gamma = lyapunov_control(err, f["target_speed"], f["target_yaw_rate"], self.gains, self.params)
        margin = self.params.enclosing_radius + self.lc.margin
        origin = np.zeros(3)
        actions = {}
        for i, agent in enumerate(agents):
            if self.perception == "oracle":
                ell = infos[agent]["privileged"]["obstacle_ellipses"]
                ids = list(range(len(ell)))
            else:
                ell, ids = self._lidar_obstacles(agent, obs[i], f["speed"][i], f["steering"][i])
            ell = inflate(ell, margin)
            target = (f["e_x"][i], f["e_y"][i])
            path = obs[i, self.layout["target_path"]].astype(float).reshape(-1, 2)
            choice = self.selectors[agent].select(ell, ids, origin, target, path)
            vi, gi = float(v[i]), float(gamma[i])
            if choice is not None:
                vi, gi = avoidance_command(choice[0], origin, vi, choice[1], self.lc, self.params)
            actions[agent] = np.array([2.0 * vi / self.params.v_max - 1.0, gi / self.params.gamma_max], dtype=np.float32).clip(-1, 1)
        return actions

    def _lidar_obstacles(self, agent: str, obs_row: np.ndarray, v: float, gamma: float):
        """Ellipses (vehicle frame) fitted to this step's scan, with ids matched to the previous step's."""
        L = self.layout
        ranges = obs_row[L["lidar"]].astype(float)
        nb = obs_row[L["neighbours"]].astype(float).reshape(-1, 4)[:, :2]
        # the scan and the neighbours are relative to the footprint centre; ellipses move to the rear-axle frame
        off = self.params.center_offset
        exclude = nb
        ell = ellipses_from_scan(
            ranges,
            self.bearings,
            self.lidar_cfg.max_range,
            full_circle=self.lidar_cfg.fov >= 2 * math.pi - 1e-9,
            exclude=exclude,
            exclude_radius=self.params.enclosing_radius + 0.3,
        )
        ell[:, 0] += off
        # dead reckoning: where the remembered obstacles are in this step's frame
        dt = self.env.dt if hasattr(self.env, "dt") else vm.T_S
        x, y, th = vm.arc_pose(0.0, 0.0, 0.0, vm.curvature(gamma, self.params.wheelbase), v * dt)
        c, s = math.cos(float(th)), math.sin(float(th))
        tracks = []
        for tid, centre in self._tracks[agent]:
            dx, dy = centre[0] - float(x), centre[1] - float(y)
            tracks.append((tid, np.array([c * dx + s * dy, -s * dx + c * dy])))
        ids = []
        for e in ell:
            best = min(tracks, key=lambda t: np.hypot(*(t[1] - e[:2])), default=None)
            if best is not None and np.hypot(*(best[1] - e[:2])) < _MATCH_RADIUS and best[0] not in ids:
                ids.append(best[0])
            else:
                ids.append(self._next_id[agent])
                self._next_id[agent] += 1
        self._tracks[agent] = [(tid, e[:2].copy()) for tid, e in zip(ids, ell)]
        return ell, ids
