"""The expert's estimate of its target from the broadcasts it receives (SPEC 8; a choice where the paper,
whose link is ideal, is silent).

Each follower holds the last broadcast it received: the target's pose, v_T and omega_T as they were
``broadcast_age`` seconds ago (the observation's last term), seen from where the follower believes it is now.
:class:`TargetEstimator` turns that into an estimate of the target *now*:

1. **Prediction**: the broadcast target moves on along its arc for its age (:func:`arc`), its speed and yaw
   rate changing at the rates the broadcasts received show (filtered, ``TREND_GAIN``; where the speed is
   not noisy): a late or lost packet no longer makes the target jump back. The speed and yaw rate fed
   forward to the control law move on only over the age beyond the link's latency (the lost packets), so
   a steady delay does not amplify their changes.
2. **Filter**: the estimate is carried from step to step (the target along its arc for one step, the
   follower's own motion from its applied (v, gamma) by dead reckoning), then corrected towards the
   prediction with the steady-state gains of Kalman filters whose measurement noise is the link's configured
   noise (``ConditionsConfig``: the follower knows its link's specification, as it would know its
   sensors'): along the target's heading, position and speed together (a constant-velocity model with white
   acceleration of ``ACCEL_STD``: the positions tell the speed where the speed is noisier); across it, the
   heading and the yaw rate each a random walk of ``PROCESS_STD`` per step. With no noise configured every
   gain is 1 and the estimate is the prediction itself.

On the ideal link (age 0, no noise) the estimate is the observation, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from fleet_env.vehicle import curvature, wrap_angle

#: process noise per 0.1 s step of the target's (cross-track position [m], heading [rad], yaw rate [rad/s]):
#: about what its motion adds to a constant-arc prediction in one step
PROCESS_STD = (0.02, 0.01, 0.005)
ACCEL_STD = 0.1  # [m/s^2] the target's along-track acceleration, as white noise (small: a smooth speed estimate)
#: the filter on the broadcasts' speed and yaw-rate changes: the share of a new difference taken per broadcast
TREND_GAIN = 0.3
#: [m] the least position noise the along-track filter assumes once any noise is configured: with exact
#: positions its steady state differentiates them with a pole at -1 (a speed estimate that alternates)
POSITION_FLOOR = 0.005


def arc(x, y, theta, v, omega, t):
    """A pose moving on at speed v and yaw rate omega for t seconds (an exact arc; a straight line when
    omega t = 0): (x', y', theta')."""
    half = 0.5 * omega * t
    chord = v * t * np.sinc(half / math.pi)  # 2 (v / omega) sin(omega t / 2), and v t at omega = 0
    return x + chord * np.cos(theta + half), y + chord * np.sin(theta + half), theta + 2.0 * half


def kalman_gain(process_std: float, measurement_std: float) -> float:
    """The steady-state gain of a scalar random walk (process variance q per step) observed with noise
    variance r: P = (q + sqrt(q^2 + 4 q r)) / 2 before the update, K = P / (P + r); 1 when r = 0."""
    q, r = process_std**2, measurement_std**2
    if r == 0.0:
        return 1.0
    p = 0.5 * (q + math.sqrt(q * q + 4.0 * q * r))
    return p / (p + r)


def along_track_gain(accel_std: float, position_std: float, speed_std: float, dt: float) -> np.ndarray:
    """The steady-state Kalman gain (2, 2) of (s, v) with s' = v, white acceleration ``accel_std``, both
    measured (noise ``position_std``, ``speed_std``), step ``dt``: the identity when neither is noisy."""
    if position_std == 0.0 and speed_std == 0.0:
        return np.eye(2)
    F = np.array([[1.0, dt], [0.0, 1.0]])
    G = np.array([[0.5 * dt * dt], [dt]])
    Q, R = accel_std**2 * (G @ G.T), np.diag([position_std**2, speed_std**2])
    P = np.eye(2)
    for _ in range(2000):  # the Riccati recursion to its fixed point
        prior = F @ P @ F.T + Q
        K = prior @ np.linalg.inv(prior + R)
        P = (np.eye(2) - K) @ prior
    return K


class TargetEstimator:
    """Estimates for ``n_rows`` followers (rows of a flattened (copy, follower) batch) on a link with the
    conditions ``cond`` (:class:`fleet_env.conditions.ConditionsConfig`), step ``dt`` [s], vehicles of
    wheelbase ``wheelbase`` [m] and least turning radius ``r_c_min`` [m]."""

    def __init__(self, n_rows: int, cond, dt: float, wheelbase: float, r_c_min: float):
        self.dt, self.wheelbase = float(dt), float(wheelbase)
        position = math.hypot(cond.broadcast_position_std, cond.localisation_position_std)
        heading = math.hypot(cond.broadcast_heading_std, cond.localisation_heading_std)
        speed = cond.broadcast_speed_std
        self.gains = tuple(kalman_gain(q, r) for q, r in zip(PROCESS_STD, (position, heading, speed / r_c_min)))
        self.along = along_track_gain(ACCEL_STD, max(position, POSITION_FLOOR) if position or speed else 0.0, speed, self.dt)
        self.exact = all(k == 1.0 for k in self.gains) and bool(np.all(self.along == np.eye(2)))  # no noise
        self.ideal = self.exact and cond.latency_steps == 0 and cond.packet_loss == 0.0
        self.trend = speed == 0.0  # the broadcasts' speed and yaw-rate changes are believed
        self.latency = cond.latency_steps * self.dt
        self.state = np.full((int(n_rows), 5), np.nan)  # x, y, theta (own frame), v, omega; NaN: none yet
        # per row: its clock [s], the last broadcast's send time, v_T, omega_T, and their rates of change
        self.clock = np.zeros(int(n_rows))
        self.last = np.full((int(n_rows), 5), np.nan)

    def reset(self, rows=None) -> None:
        """Forget the estimates of ``rows`` (default all)."""
        sel = slice(None) if rows is None else np.asarray(rows)
        self.state[sel], self.last[sel], self.clock[sel] = np.nan, np.nan, 0.0

    def _rates(self, rows, v_t, omega_t, age):
        """The rates of change (n,) of v_T and omega_T, from the last two broadcasts received (0 until two)."""
        self.clock[rows] += self.dt
        sent = self.clock[rows] - age
        last = self.last[rows]
        new = ~(np.abs(sent - last[:, 0]) < 0.5 * self.dt)  # (NaN: the first one)
        span = sent - last[:, 0]
        with np.errstate(invalid="ignore", divide="ignore"):
            dv, dw = (v_t - last[:, 1]) / span, (omega_t - last[:, 2]) / span
        first = np.isnan(last[:, 0])
        before = np.nan_to_num(last[:, 3:5])
        fresh = before + TREND_GAIN * (np.stack([dv, dw], axis=-1) - before)  # (a first-order filter per broadcast)
        rates = np.where((new & ~first)[:, None], fresh, before)
        self.last[rows] = np.where(new[:, None], np.column_stack([sent, v_t, omega_t, rates]), np.column_stack([last[:, :3], rates]))
        return rates[:, 0], rates[:, 1]

    def estimate(self, rows, e_x, e_y, e_theta, v_t, omega_t, age, own_v, own_gamma):
        """The target now (e_x, e_y, e_theta, v_T, omega_T), arrays (n,), for the followers ``rows`` (n,)
        that observe the broadcast (e_x .. omega_T, ``age`` [s]) after driving (own_v, own_gamma) for the
        last step."""
        if self.ideal:
            return e_x, e_y, e_theta, v_t, omega_t
        rows = np.asarray(rows)
        if self.trend:  # the speed and yaw rate moving on at their last rates over the age
            a_v, a_w = self._rates(rows, v_t, omega_t, age)
            v_now, w_now = v_t + a_v * age, omega_t + a_w * age
            px, py, pth = arc(e_x, e_y, e_theta, 0.5 * (v_t + v_now), 0.5 * (omega_t + w_now), age)
            # the feed-forward moves on only over what lost packets add to the link's latency: a steady
            # delay keeps it smooth (a trend over the whole latency would amplify every change of rate)
            late = np.maximum(age - self.latency, 0.0)
            v_now, w_now = v_t + a_v * late, omega_t + a_w * late
        else:
            v_now, w_now = v_t, omega_t
            px, py, pth = arc(e_x, e_y, e_theta, v_t, omega_t, age)  # the broadcast's target, now
        z = np.stack([px, py, pth, v_now, w_now], axis=-1)
        if self.exact:
            return z[:, 0], z[:, 1], z[:, 2], z[:, 3], z[:, 4]
        old = self.state[rows]
        fresh = np.isnan(old[:, 0])
        # the last estimate one step on (the target along its arc), in the frame the follower has moved to
        tx, ty, tth = arc(old[:, 0], old[:, 1], old[:, 2], old[:, 3], old[:, 4], self.dt)
        mx, my, mth = arc(0.0, 0.0, 0.0, own_v, own_v * curvature(own_gamma, self.wheelbase), self.dt)
        c, s = np.cos(mth), np.sin(mth)
        dx, dy = tx - mx, ty - my
        pred = np.stack([c * dx + s * dy, -s * dx + c * dy, tth - mth, old[:, 3], old[:, 4]], axis=-1)
        d = z - pred
        d[:, 2] = wrap_angle(d[:, 2])
        ch, sh = np.cos(pred[:, 2]), np.sin(pred[:, 2])
        along, across = ch * d[:, 0] + sh * d[:, 1], -sh * d[:, 0] + ch * d[:, 1]
        K = self.along
        ds, dv = K[0, 0] * along + K[0, 1] * d[:, 3], K[1, 0] * along + K[1, 1] * d[:, 3]
        dc = self.gains[0] * across
        est = pred + np.stack([ch * ds - sh * dc, sh * ds + ch * dc, self.gains[1] * d[:, 2], dv, self.gains[2] * d[:, 4]], axis=-1)
        est = np.where(fresh[:, None], z, est)
        est[:, 2] = wrap_angle(est[:, 2])
        self.state[rows] = est
        return est[:, 0], est[:, 1], est[:, 2], est[:, 3], est[:, 4]
