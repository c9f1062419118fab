"""Conditions beyond the paper's ideal link and localisation (SPEC 8, the paper's future work).

The leader broadcasts its followers' targets every step (Sec. IV-B: the targets are computed by the leader
and sent over Wi-Fi). :class:`Channel` models that link: each follower's observation uses the last
broadcast it received, ``latency_steps`` old, a broadcast is lost with probability ``packet_loss`` per
follower (the follower keeps the previous one), and Gaussian noise can corrupt what arrives. Localisation
noise corrupts each follower's own pose in its observation (target error and neighbours; the lidar is
relative and unaffected). All defaults are off: the ideal link of the paper. Every draw comes from the
env's generator, and none is made for a condition that is off.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from fleet_env._validate import check_declared, declared, documented


@documented
@dataclass(frozen=True)
class ConditionsConfig:
    """Link and localisation conditions (all off by default).

    Attributes:
        latency_steps: age of the broadcast a follower sees [steps of T_s] (3 = 0.3 s).
        packet_loss: probability that a follower misses a broadcast, in [0, 1].
        broadcast_position_std: noise on the received target position [m].
        broadcast_heading_std: noise on the received target heading [rad].
        broadcast_speed_std: noise on the received target speed [m/s] (and yaw rate, scaled by 1/r_c_min).
        localisation_position_std: noise on the follower's own position in its observation [m].
        localisation_heading_std: noise on the follower's own heading in its observation [rad].
    """

    latency_steps: int = declared(0, int, 0, 1000, unit="steps")
    packet_loss: float = declared(0.0, float, 0.0, 1.0)
    broadcast_position_std: float = declared(0.0, float, 0.0, 100.0, unit="m")
    broadcast_heading_std: float = declared(0.0, float, 0.0, 100.0, unit="rad")
    broadcast_speed_std: float = declared(0.0, float, 0.0, 100.0, unit="m/s")
    localisation_position_std: float = declared(0.0, float, 0.0, 100.0, unit="m")
    localisation_heading_std: float = declared(0.0, float, 0.0, 100.0, unit="rad")

    def __post_init__(self) -> None:
        check_declared(self, "conditions")

    @property
    def ideal_link(self) -> bool:
        return (self.latency_steps == 0 and self.packet_loss == 0.0 and self.broadcast_position_std == 0.0
                and self.broadcast_heading_std == 0.0 and self.broadcast_speed_std == 0.0)

    @property
    def ideal_localisation(self) -> bool:
        return self.localisation_position_std == 0.0 and self.localisation_heading_std == 0.0


class Channel:
    """The leader -> followers link for N followers: what each follower has received."""

    def __init__(self, cfg: ConditionsConfig, n: int, r_c_min: float):
        self.cfg, self.n, self.r_c_min = cfg, n, r_c_min

    def reset(self, pose: np.ndarray, v: np.ndarray, omega: np.ndarray, path: np.ndarray) -> None:
        """At reset every follower holds the first broadcast, exact (the link starts synchronised).
        ``path``: (N, K, 2) the targets' previewed positions (sent with them)."""
        packet = (pose.copy(), v.copy(), omega.copy(), path.copy())
        self._history = deque([packet] * (self.cfg.latency_steps + 1), maxlen=self.cfg.latency_steps + 1)
        self.pose, self.v, self.omega, self.path = (a.copy() for a in packet)
        self.age = np.zeros(self.n, dtype=int)  # steps since each follower's broadcast was sent

    def transmit(self, pose: np.ndarray, v: np.ndarray, omega: np.ndarray, path: np.ndarray, rng: np.random.Generator) -> None:
        """The leader sends this step's targets (and their previewed path); each follower receives the one
        ``latency_steps`` old. Position noise shifts a target and its path alike."""
        c = self.cfg
        self._history.append((pose.copy(), v.copy(), omega.copy(), path.copy()))
        sent_pose, sent_v, sent_omega, sent_path = self._history[0]
        got = np.ones(self.n, dtype=bool) if c.packet_loss == 0.0 else rng.random(self.n) >= c.packet_loss
        new_pose, new_v, new_omega, new_path = sent_pose.copy(), sent_v.copy(), sent_omega.copy(), sent_path.copy()
        if c.broadcast_position_std > 0:
            shift = rng.normal(0.0, c.broadcast_position_std, (self.n, 2))
            new_pose[:, :2] += shift
            new_path += shift[:, None, :]
        if c.broadcast_heading_std > 0:
            new_pose[:, 2] += rng.normal(0.0, c.broadcast_heading_std, self.n)
        if c.broadcast_speed_std > 0:
            new_v += rng.normal(0.0, c.broadcast_speed_std, self.n)
            new_omega += rng.normal(0.0, c.broadcast_speed_std / self.r_c_min, self.n)
        self.pose[got], self.v[got], self.omega[got], self.path[got] = new_pose[got], new_v[got], new_omega[got], new_path[got]
        self.age = np.where(got, c.latency_steps, self.age + 1)

    def localise(self, pose: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The followers' own poses (N, 3) as they believe them to be."""
        c = self.cfg
        if c.ideal_localisation:
            return pose
        out = pose.copy()
        if c.localisation_position_std > 0:
            out[:, :2] += rng.normal(0.0, c.localisation_position_std, (self.n, 2))
        if c.localisation_heading_std > 0:
            out[:, 2] += rng.normal(0.0, c.localisation_heading_std, self.n)
        return out
