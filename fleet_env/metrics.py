r"""Episode metrics per follower and for the fleet, recorded from the ParallelEnv's infos.

Use::

    rec = EpisodeRecorder(env)
    obs, infos = env.reset(seed=0); rec.reset(infos)
    while env.agents:
        obs, rewards, terms, truncs, infos = env.step(policy.act(obs, infos))
        rec.record(infos, rewards)
    summary = rec.summary()      # {"followers": {agent: {...}}, "fleet": {...}}

| metric | meaning |
|---|---|
| mean_tracking_error, max_tracking_error | distance to the virtual target [m] |
| max_tracking_error_after_start | the largest after the first ``AFTER_START`` = 10 s (NaN if shorter): without the start offset |
| min_vehicle_distance | closest centre-to-centre distance to any vehicle [m] |
| collisions | steps with a contact |
| smoothness | mean squared step change of the normalised command ((dv/v_max)^2 + (dgamma/gamma_max)^2) |
| saturation | fraction of steps with v at v_max or |gamma| at gamma_max |
| return | sum of rewards |
| fleet: reconfigurations | list of {from, to, start_s, end_s, settling_time_s} (settling: 5 % of the initial formation error) |
| fleet: route_completion | leader's progress along its route, 0..1 |
| fleet: steps | steps recorded |
| fleet: leader_contact | the episode ended before its horizon with no follower in a contact: on the leader's |
| fleet: collision_free | no follower contact and no leader contact |
| fleet: target_curvature | eq. (22)'s ratio: the largest r_c_min \|omega_T\| / v_T of any target with v_T >= 0.1 m/s (<= 1: attainable) |
| fleet: target_speed | eq. (21)'s ratio: the largest v_T / v_max of any target (<= 1: attainable) |
"""

from __future__ import annotations

import math

import numpy as np


class EpisodeRecorder:
    def __init__(self, env):
        from fleet_env import unwrap

        self.env = unwrap(env)
        self.reset()

    def reset(self, infos: dict | None = None) -> None:
        self.rows: dict[str, dict[str, list]] = {}
        self.formations: list[np.ndarray] = []
        self.reconfiguring: list[bool] = []  # per recorded step
        self.progress = 0.0
        self.steps = 0
        self.curvature, self.speed = 0.0, 0.0  # the targets' largest r_c_min |omega_T| / v_T and v_T so far
        if infos:
            self.formations.append(next(iter(infos.values()))["formation"])

    def record(self, infos: dict, rewards: dict | None = None) -> None:
        self.steps += 1
        for agent, info in infos.items():
            row = self.rows.setdefault(agent, {"err": [], "near": [], "coll": [], "cmd": [], "rew": []})
            row["err"].append(info["tracking_error"])
            row["near"].append(info["nearest_vehicle_distance"])
            row["coll"].append(bool(info["collision"]))
            row["cmd"].append(np.asarray(info["command"], dtype=float))
            row["rew"].append(0.0 if rewards is None else float(rewards.get(agent, 0.0)))
            v, omega = (float(x) for x in info["target_velocity"])
            self.speed = max(self.speed, abs(v))
            if abs(v) >= 0.1:
                self.curvature = max(self.curvature, abs(omega) / abs(v))
        if infos:
            fleet = next(iter(infos.values()))  # the fleet's entries are the same in every agent's info
            self.formations.append(fleet["formation"])
            self.reconfiguring.append(bool(fleet["reconfiguring"]))
            self.progress = float(fleet["route_progress"])

    def summary(self) -> dict:
        p = self.env.params
        dt = self.env.dt
        start = int(round(AFTER_START / dt))
        followers = {}
        for agent, row in self.rows.items():
            cmd = np.asarray(row["cmd"])
            d = np.diff(cmd, axis=0) if len(cmd) > 1 else np.zeros((0, 2))
            smooth = float(np.mean((d[:, 0] / p.v_max) ** 2 + (d[:, 1] / p.gamma_max) ** 2)) if len(d) else 0.0
            sat = (cmd[:, 0] >= p.v_max - 1e-9) | (np.abs(cmd[:, 1]) >= p.gamma_max - 1e-9)
            followers[agent] = {
                "mean_tracking_error": float(np.mean(row["err"])),
                "max_tracking_error": float(np.max(row["err"])),
                "max_tracking_error_after_start": float(np.max(row["err"][start:])) if len(row["err"]) > start else math.nan,
                "min_vehicle_distance": float(np.min(row["near"])),
                "collisions": int(np.sum(row["coll"])),
                "smoothness": smooth,
                "saturation": float(np.mean(sat)),
                "return": float(np.sum(row["rew"])),
            }
        recs = []
        F = np.asarray(self.formations) if self.formations else np.zeros((0, 0, 2))
        for ev in getattr(self.env.leader, "events", []):
            start, end = ev["start_step"], ev["end_step"]
            settle = math.nan
            if len(F) > start:
                target = self.env.scenario.formations[ev["to"]]
                err = np.linalg.norm((F[start:] - target).reshape(len(F) - start, -1), axis=1)
                below = np.flatnonzero(err <= 0.05 * err[0]) if err[0] > 0 else np.array([0])
                if len(below):
                    settle = float(below[0] * dt)
            recs.append({
                "from": ev["from"],
                "to": ev["to"],
                "start_s": start * dt,
                "end_s": None if end is None else end * dt,
                "settling_time_s": settle,
            })
        # an episode that ended before its horizon with no follower in a contact ended on the leader's
        leader_contact = bool(
            not self.env.agents and self.steps < getattr(self.env, "max_steps", math.inf)
            and all(f["collisions"] == 0 for f in followers.values())
        )
        fleet = {
            "steps": self.steps,
            "mean_tracking_error": float(np.mean([f["mean_tracking_error"] for f in followers.values()])) if followers else math.nan,
            "max_tracking_error": float(np.max([f["max_tracking_error"] for f in followers.values()])) if followers else math.nan,
            "max_tracking_error_after_start": float(np.max([f["max_tracking_error_after_start"] for f in followers.values()])) if followers else math.nan,
            "min_vehicle_distance": float(np.min([f["min_vehicle_distance"] for f in followers.values()])) if followers else math.nan,
            "collisions": int(np.sum([f["collisions"] for f in followers.values()])),
            "collision_free": all(f["collisions"] == 0 for f in followers.values()) and not leader_contact,
            "leader_contact": leader_contact,
            "smoothness": float(np.mean([f["smoothness"] for f in followers.values()])) if followers else math.nan,
            "saturation": float(np.mean([f["saturation"] for f in followers.values()])) if followers else math.nan,
            "reconfigurations": recs,
            "route_completion": self.progress,
            "target_curvature": self.curvature * p.r_c_min,
            "target_speed": self.speed / p.v_max,
        }
        return {"followers": followers, "fleet": fleet}


def json_ready(x):
    """``x`` for ``json.dumps(..., allow_nan=False)``: NaN as None (JSON ``null``), numpy scalars and arrays as
    Python numbers and lists."""
    if isinstance(x, np.ndarray):
        return json_ready(x.tolist())
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        x = x.item()
    if isinstance(x, float) and math.isnan(x):
        return None
    if isinstance(x, dict):
        return {k: json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_ready(v) for v in x]
    return x


#: The table's "max err" reads the largest tracking error after this long [s]: the followers start off
#: their targets (the start offset), which would otherwise be every follower's maximum.
AFTER_START = 10.0


def format_table(summary: dict) -> str:
    """The summary as a plain-text table."""
    cols = ["mean_tracking_error", "max_tracking_error_after_start", "min_vehicle_distance", "collisions", "smoothness", "saturation"]
    head = ["agent", "mean err [m]", f"max err after {AFTER_START:.0f} s [m]", "min dist [m]", "collisions", "smoothness", "saturation"]
    rows = [head]
    for agent, m in summary["followers"].items():
        rows.append([agent] + [f"{m[c]:.3f}" if isinstance(m[c], float) else str(m[c]) for c in cols])
    fl = summary["fleet"]
    rows.append(["fleet"] + [f"{fl[c]:.3f}" if isinstance(fl[c], float) else str(fl[c]) for c in cols])
    widths = [max(len(r[k]) for r in rows) for k in range(len(head))]
    lines = ["  ".join(cell.rjust(w) for cell, w in zip(r, widths)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    extra = [f"route completion {fl['route_completion']:.1%}, steps {fl['steps']}"]
    for r in fl["reconfigurations"]:
        end = "not finished" if r["end_s"] is None else f"done {r['end_s']:.1f} s"
        extra.append(f"reconfiguration {r['from']} -> {r['to']}: start {r['start_s']:.1f} s, settled (5 %) after {r['settling_time_s']:.1f} s, {end}")
    return "\n".join(lines + extra)
