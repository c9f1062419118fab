"""The paper's expert follower: Lyapunov target reaching (SPEC 5) + elliptic limit-cycle avoidance (SPEC 6).

``ExpertPolicy(env, perception="oracle" | "lidar")`` has the interface every policy of this project has:
``reset(seed=None)`` and ``act(observations, infos=None) -> {agent: action}`` in the env's normalised action
space (:mod:`fleet_env.actions`). On a :func:`fleet_env.vector_env` it acts on the whole batch:
``act(obs, infos)`` with ``obs`` (num_envs, N, D) and the vector env's infos gives actions (num_envs, N, 2)
(``reset(copies=...)`` forgets the memory of the copies that were reset). It lives beside the controllers it
combines (the env's single-follower view uses it for the other followers; :mod:`baselines` registers it).
Everything is computed in each follower's own frame from its observation:

* target reaching from (e_x, e_y, e_theta, v_T, omega_T), predicted over the broadcast's age and filtered
  against the link's noise (:class:`fleet_env.control.estimator.TargetEstimator`; on the ideal link the
  observation itself; ``noise_filter=False`` keeps the prediction and drops the noise filter, whose estimate
  carries the noise of earlier steps: BC's labels, ``training.bc.NOISE_FILTER``);
* anticipatory avoidance: an obstacle counts once it cuts the polyline follower -> target -> the target's
  previewed path (the observation's ``target_path``), with the selector's release hysteresis
  (:class:`fleet_env.control.limit_cycle.AvoidanceSelector`);
* obstacles: ``"oracle"`` reads the true enclosing ellipses from ``infos[agent]["obstacle_ellipses"]`` (the
  first ``n_obstacles`` rows);
  ``"lidar"`` uses only the observation: it remembers the scan's hit points for a short while, drops the
  points on the observed neighbours, clusters them and fits ellipses (SPEC 6's substitute;
  :class:`fleet_env.control.perception.ScanMemory`). Its memory (points and avoidance) is carried between
  steps by dead reckoning with the follower's own (v, gamma) and the shared kinematics
  (:func:`fleet_env.vehicle.arc_pose`). An obstacle its beams place dead ahead, the path passing near
  its centre, is gone round on the side away from the nearer vehicle (``SIDE_BAND``, :func:`open_side`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from fleet_env import unwrap
from fleet_env import vehicle as vm
from fleet_env.control.ellipses import inflate
from fleet_env.control.estimator import TargetEstimator
from fleet_env.control.limit_cycle import AvoidanceSelector, avoidance_command, path_offset
from fleet_env.control.lyapunov import errors_from_frame, lyapunov_control
from fleet_env.control.perception import ScanMemory, moved_frame

_MATCH_RADIUS = 1.5  # [m] a lidar ellipse within this of a remembered one is the same obstacle
#: yielding to a vehicle ahead: one within YIELD_CONE of the heading whose closest approach in the next
#: YIELD_HORIZON seconds (constant relative velocity) is under YIELD_SAFE metres is a danger; the speed
#: command is then scaled by (d - YIELD_STOP) / (YIELD_SLOW - YIELD_STOP), clipped to [0, 1], d its distance
YIELD_CONE, YIELD_HORIZON, YIELD_SAFE, YIELD_STOP, YIELD_SLOW = math.radians(75.0), 2.0, 2.2, 1.8, 3.0
#: the lidar expert: an obstacle whose fitted centre is within SIDE_BAND across the follower's heading and
#: of the target's path, when its avoidance starts, is gone round on the side away from the nearer vehicle
#: (:func:`open_side`), not by the paper's rule: a box 5-10 m ahead between the beams at +-22.5 deg is hit
#: by the one beam ahead only, which places it to within 1-2 m across, so the rule's side is a coin toss
SIDE_BAND = 1.0
#: the ``ConditionsConfig`` noise levels the estimator filters (``noise_filter=False`` sets them to 0 for it)
NOISE_FIELDS = ("broadcast_position_std", "broadcast_heading_std", "broadcast_speed_std", "localisation_position_std",
                "localisation_heading_std")


class ExpertPolicy:
    """Expert followers for a fleet_env env (or a wrapper of one): the single env, or a vector env."""

    def __init__(self, env, perception: str = "oracle", noise_filter: bool = True):
        """``noise_filter=False``: the target estimate is the prediction over the broadcast's age alone,
        with the Kalman gains of a noise-free link (:class:`TargetEstimator`; with them it follows the trend of
        the broadcasts' speed, as on a link without speed noise): the action follows the observation it acts
        on, not the filter's memory of earlier steps' noise (``training.bc``'s labels)."""
        if perception not in ("oracle", "lidar"):
            raise ValueError(f"perception must be 'oracle' or 'lidar', got {perception!r}")
        if not isinstance(noise_filter, bool):
            raise ValueError(f"noise_filter must be True or False, got {noise_filter!r}")
        self.noise_filter = noise_filter
        self.env = unwrap(env)
        self.perception = perception
        self.layout = self.env.observation_layout
        self.params: vm.VehicleParams = self.env.params
        ctrl = self.env.config.control
        self.gains, self.lc = ctrl.gains, ctrl.limit_cycle
        self.lidar_cfg = self.env.config.observation.lidar
        self.bearings = self.lidar_cfg.bearings()
        self.agents = list(self.env.possible_agents)
        self.n_copies = getattr(self.env, "num_envs", 1)
        self.reset()

    def reset(self, seed: int | None = None, copies=None) -> None:
        """Forget the avoidance memory (of the copies ``copies`` of a vector env; default all). The expert
        draws no random numbers; ``seed`` is accepted for the common policy interface."""
        n = len(self.agents)
        if copies is not None:
            copies = np.asarray(copies).reshape(-1).tolist()
            bad = [c for c in copies if not (isinstance(c, int) and 0 <= c < self.n_copies)]
            if bad:
                raise ValueError(f"reset(copies=...): copies must be integers in [0, {self.n_copies}), got {bad}")
        keys = [(c, i) for c in (range(self.n_copies) if copies is None else copies) for i in range(n)]
        if copies is None:
            self.selector = AvoidanceSelector(self.lc, self.n_copies * n)  # row c * N + i: copy c's follower i
            self.estimator = TargetEstimator(self.n_copies * n, self._link(), self.env.dt, self.params.wheelbase, self.params.r_c_min)
            self._tracks, self._next_id = {}, {}
            self._memory = ScanMemory(self.bearings, self.lidar_cfg.max_range, self.env.dt, self.params)
        else:
            self.selector.reset([c * n + i for c, i in keys])
            self.estimator.reset([c * n + i for c, i in keys])
        for key in keys:
            self._tracks[key] = []
            self._memory.forget(key)
            self._next_id[key] = 0

    def _link(self):
        """The link specification the estimator is tuned to: the env's conditions, without their noise when
        ``noise_filter`` is off (latency and packet loss kept: the prediction over the broadcast's age)."""
        cond = self.env.config.conditions
        if self.noise_filter:
            return cond
        return dataclasses.replace(cond, **{name: 0.0 for name in NOISE_FIELDS})

    def _split(self, obs: np.ndarray):
        L = self.layout
        col = lambda name: obs[..., L[name]][..., 0].astype(float)  # noqa: E731
        names = ("e_x", "e_y", "sin_e_theta", "cos_e_theta", "target_speed", "target_yaw_rate", "speed", "steering", "broadcast_age")
        return {name: col(name) for name in names}

    def act(self, observations, infos=None):
        """{agent: action} for the single env's dicts; actions (num_envs, N, 2) for a vector env's arrays."""
        if isinstance(observations, dict):
            agents = [a for a in self.agents if a in observations]
            if not agents:
                return {}
            if self.perception == "oracle" and infos is None:
                raise ValueError("ExpertPolicy(perception='oracle') needs the env's infos (privileged obstacle ellipses)")
            obs = np.stack([np.asarray(observations[a]) for a in agents])[None]
            rows = [(0, self.agents.index(a)) for a in agents]
            ell = None
            if self.perception == "oracle":
                ell = np.stack([infos[a]["obstacle_ellipses"] for a in agents])[None]
                ell = _padded(ell, np.array([infos[agents[0]]["n_obstacles"]]))
            actions = self._act(obs, rows, ell)[0]
            return {a: actions[j] for j, a in enumerate(agents)}
        obs = np.asarray(observations)
        if self.perception == "oracle" and infos is None:
            raise ValueError("ExpertPolicy(perception='oracle') needs the env's infos (privileged obstacle ellipses)")
        k, n = obs.shape[:2]
        rows = [(c, i) for c in range(k) for i in range(n)]
        ell = None if self.perception != "oracle" else _padded(np.asarray(infos["obstacle_ellipses"], dtype=float), infos["n_obstacles"])
        return self._act(obs, rows, ell)

    def _act(self, obs: np.ndarray, rows: list, ellipses) -> np.ndarray:
        """Actions (k, n, 2) for observations (k, n, D); ``rows`` the (copy, agent index) of each
        (flattened) row; ``ellipses`` (k, n, M, 5) the oracle ellipses in each follower's frame (NaN rows:
        none), or None (lidar)."""
        k, n = obs.shape[:2]
        f = {name: a.ravel() for name, a in self._split(obs).items()}
        flat_rows = [c * len(self.agents) + i for c, i in rows]
        sp, st = f["speed"], f["steering"]
        ex, ey, eth, v_t, w_t = self.estimator.estimate(flat_rows, f["e_x"], f["e_y"], np.arctan2(f["sin_e_theta"], f["cos_e_theta"]),
                                                        f["target_speed"], f["target_yaw_rate"], f["broadcast_age"], sp, st)
        v, gamma = lyapunov_control(errors_from_frame(ex, ey, eth), v_t, w_t, self.gains, self.params, below_zero=True)
        margin = self.params.enclosing_radius + self.lc.margin
        flat = obs.reshape(k * n, -1)
        paths = flat[:, self.layout["target_path"]].astype(float).reshape(k * n, -1, 2)
        if ellipses is not None:
            ell, ids = self._inflated(ellipses, margin).reshape(k * n, -1, 5), None
        else:
            found = [self._lidar_obstacles(key, flat[r], sp[r], st[r]) for r, key in enumerate(rows)]
            M = max([len(e) for e, _ in found] + [0])
            ell, ids = np.full((k * n, M, 5), np.nan), np.full((k * n, M), -1)
            for r, (e, i) in enumerate(found):
                ell[r, : len(e)], ids[r, : len(e)] = inflate(e, margin), i
        origin = np.zeros((k * n, 3))
        target = np.stack([ex, ey], axis=-1)
        avoid, around, m = self.selector.select(ell, origin, target, paths, ids, rows=flat_rows)
        if ellipses is None:
            m = self._open_sides(flat_rows, around, m, target, paths, flat)
        if avoid.any():
            va, ga = avoidance_command(around[avoid], origin[avoid], v[avoid], m[avoid], self.lc, self.params)
            v, gamma = np.array(v, dtype=float), np.array(gamma, dtype=float)
            v[avoid], gamma[avoid] = va, ga
        v = v * yield_factor(flat[:, self.layout["neighbours"]].astype(float).reshape(k * n, -1, 4))
        return self.env.action_map.actions(v, gamma, sp, st).reshape(k, n, 2)

    def _open_sides(self, flat_rows, around, m, target, paths, flat) -> np.ndarray:
        """The lidar expert's directions m (the selector's, for the rows ``flat_rows``): where the selector
        has just started avoiding an obstacle (``around``, in each follower's frame) whose fitted centre is
        within SIDE_BAND across the heading and of the selector's line (the follower at the origin, its
        ``target``, the target's ``paths``), the side away from the nearer observed vehicle
        (:func:`open_side`) instead of the paper's rule; kept in the selector."""
        undecided = self.selector.started[flat_rows] & (np.abs(around[:, 1]) < SIDE_BAND)
        if undecided.any():
            line = np.concatenate([np.zeros((int(undecided.sum()), 1, 2)), target[undecided][:, None], paths[undecided]], axis=1)
            undecided[undecided] = np.abs(path_offset(around[undecided], line)) < SIDE_BAND
        if not undecided.any():
            return m
        m = np.array(m)
        m[undecided] = open_side(flat[undecided][:, self.layout["neighbours"]].astype(float).reshape(int(undecided.sum()), -1, 4))
        self.selector.m[np.asarray(flat_rows)[undecided]] = m[undecided]
        return m

    def _inflated(self, ellipses: np.ndarray, margin: float) -> np.ndarray:
        """The oracle ellipses (k, n, M, 5) inflated by ``margin``. Inflation changes only the semi-axes,
        which are the same in every follower's frame and for a whole episode: they are computed once per
        copy and layout (when a copy's semi-axes differ from the last call's)."""
        axes = ellipses[:, 0, :, 2:4]  # (k, M, 2)
        last = getattr(self, "_axes", None)
        if last is None or last[0].shape != axes.shape:
            last = self._axes = (np.full(axes.shape, np.nan), np.full(axes.shape, np.nan))
        same = ((last[0] == axes) | (np.isnan(last[0]) & np.isnan(axes))).all(axis=(1, 2))
        if not same.all():
            new = ~same
            grown = np.ones(axes[new].shape[:2] + (5,))
            grown[..., 2:4] = axes[new]
            last[0][new], last[1][new] = axes[new], inflate(grown.reshape(-1, 5), margin).reshape(grown.shape)[..., 2:4]
        out = ellipses.copy()
        out[..., 2:4] = last[1][:, None]
        return out

    def _lidar_obstacles(self, agent, obs_row: np.ndarray, v: float, gamma: float):
        """Ellipses (vehicle frame) fitted to the remembered scans, with ids matched to the previous step's."""
        L = self.layout
        ranges = obs_row[L["lidar"]].astype(float)
        nb = obs_row[L["neighbours"]].astype(float).reshape(-1, 4)[:, :2]
        ell = self._memory.update(agent, ranges, nb, v, gamma)  # (the rear-axle frame)
        # dead reckoning: where the remembered obstacles are in this step's frame
        known = self._tracks[agent]
        moved = moved_frame(np.array([centre for _, centre in known]).reshape(-1, 2), v, gamma, self.env.dt, self.params)
        tracks = [(tid, centre) for (tid, _), centre in zip(known, moved)]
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


def yield_factor(neighbours: np.ndarray) -> np.ndarray:
    """The share (n,) of its speed command a follower keeps for the observed vehicles ``neighbours``
    (n, K, 4) rows (dx, dy, dvx, dvy) in its frame (the module's ``YIELD_*``): a follower whose detour or
    lag brings it onto a vehicle ahead gives way (the paper keeps vehicles apart through their targets, which
    a follower off its target no longer guarantees). 1 in formation: no vehicle closes in on another."""
    d, dv = neighbours[..., 0] + 1j * neighbours[..., 1], neighbours[..., 2] + 1j * neighbours[..., 3]
    ahead = (neighbours[..., 0] > 0.0) & (np.abs(np.angle(d)) <= YIELD_CONE)
    speed2 = np.abs(dv) ** 2
    t = np.clip(-np.real(d * dv.conjugate()) / np.where(speed2 > 0.0, speed2, 1.0), 0.0, YIELD_HORIZON)
    danger = ahead & (np.abs(d + dv * t) < YIELD_SAFE)
    share = np.clip((np.abs(d) - YIELD_STOP) / (YIELD_SLOW - YIELD_STOP), 0.0, 1.0)
    return np.where(danger, share, 1.0).min(axis=1) if neighbours.shape[1] else np.ones(len(neighbours))


def open_side(neighbours: np.ndarray) -> np.ndarray:
    """The direction m (n,) (+1: round on the left, -1: on the right) towards the side whose nearest
    observed vehicle (``neighbours`` (n, K, 4) rows (dx, dy, dvx, dvy) in the follower's frame) is the
    farther; on the left where the two are as near. A vehicle behind counts too: a neighbour just behind
    on a side drives on into a detour to that side."""
    d = np.hypot(neighbours[..., 0], neighbours[..., 1])
    left = np.where(neighbours[..., 1] > 0.0, d, np.inf).min(axis=1, initial=np.inf)
    right = np.where(neighbours[..., 1] < 0.0, d, np.inf).min(axis=1, initial=np.inf)
    return np.where(left >= right, 1, -1)


def _padded(ellipses: np.ndarray, counts) -> np.ndarray:
    """The infos' ellipses (k, n, M, 5) with the rows past each copy's ``n_obstacles`` (k,) as NaN."""
    out = np.array(ellipses, dtype=float)
    past = np.arange(out.shape[2])[None, None, :] >= np.asarray(counts).reshape(-1, 1, 1)
    out[np.broadcast_to(past, out.shape[:3])] = np.nan
    return out
