"""Reproduce the paper's Section VI experiment: figures in the paper's layout and its claims checked.

``fleet-env reproduce [--out DIR] [--max-steps N]`` runs the ``paper`` scenario with the expert (oracle)
and writes, under DIR:

* ``fig12_trajectories.png``: the three vehicles' paths, the obstacle, formation snapshots;
* ``fig13a_distances.png``: inter-vehicle distances with the d_T_min line;
* ``fig13b_formation.png``: h_i(t) and l_i(t);
* ``fig13c_commands.png``: v and gamma of every vehicle with their limits;
* ``fig9_sfr.png``: the two-target SFR of Fig. 9 (gains a_1 = -0.5, a_2 = -1, a_12 = -0.5, d_T_min = 0.5 m)
  on the pair F^i = {(-2, -1), (-2, 1)} -> F^n = {(-1.5, 0), (-2.5, 0)}: the vertices swap sides while their
  distance shrinks from 2 m to 1 m, target 2 falling back, as in the paper's description;
* ``claims.json``: each claim of the paper with its statement, the measured figure and pass/fail;
* ``measured.json``: the figures of the README's "Measured" paragraph (:func:`measured`).

The command exits with status 1 when a claim fails. Needs matplotlib (the ``plot`` extra).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from fleet_env._files import write_atomic
from fleet_env import formation as fm

FIG9_FROM = np.array([[-2.0, -1.0], [-2.0, 1.0]])
FIG9_TO = np.array([[-1.5, 0.0], [-2.5, 0.0]])
FIG9_A = fm.reconfiguration_matrix([-0.5, -1.0], {(0, 1): -0.5})
FIG9_D_MIN = 0.5


def run_paper(max_steps: int | None = None, seed: int = 0) -> dict:
    """One expert episode on ``paper``; returns its time series."""
    import fleet_env
    from fleet_env.rollout import make_policy, run_episode

    env = fleet_env.parallel_env("paper", **({"max_steps": max_steps} if max_steps else {}))
    rows = {k: [] for k in ("pose", "v", "gamma", "formation", "error", "collision", "target_velocity", "reconfiguring", "command")}

    def record(infos, collision: bool) -> None:
        rows["reconfiguring"].append(env.leader.reconfiguring)
        rows["pose"].append(env.world.pose.copy())
        rows["v"].append(env.world.v.copy())
        rows["gamma"].append(env.world.gamma.copy())
        rows["formation"].append(env.leader.formation.copy())
        rows["error"].append([i["tracking_error"] for i in infos.values()])
        rows["collision"].append(collision)
        rows["target_velocity"].append(np.array([i["target_velocity"] for i in infos.values()]))

    class _Recording:
        """The expert, recording the state before each step (and its commands, before the world)."""

        def __init__(self):
            self.policy = make_policy("expert", env)

        def reset(self, seed=None):
            self.policy.reset(seed=seed)

        def act(self, obs, infos):
            if not rows["pose"]:
                record(infos, False)
            actions = self.policy.act(obs, infos)
            rows["command"].append(np.stack(env.action_map.commands(np.stack([actions[a] for a in env.agents]), env.engine.v[0, 1:], env.engine.gamma[0, 1:]), axis=-1))
            return actions

    run_episode(env, _Recording(), seed, lambda actions, out: record(out[4], any_contact(env)))
    series = {k: np.asarray(v) for k, v in rows.items()}
    series["t"] = np.arange(len(series["pose"])) * env.dt
    series["events"] = [dict(e) for e in env.leader.events]
    series["env"] = env
    return series


def any_contact(env) -> bool:
    """A contact of any vehicle of the single env ``env`` in its last step, the leader's too (the
    followers' infos carry only their own)."""
    return bool(env.engine.hit[0].any())


def _distances(pose: np.ndarray, params) -> tuple[np.ndarray, list[tuple[int, int]]]:
    from fleet_env.vehicle import footprint_centres

    n = pose.shape[1]
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    c = np.stack([footprint_centres(p, params) for p in pose])  # (T, n, 2)
    return np.stack([np.linalg.norm(c[:, i] - c[:, j], axis=1) for i, j in pairs], axis=1), pairs


def claims(series: dict) -> list[dict]:
    """The paper's claims (Sec. VI-B), measured on the run."""
    env = series["env"]
    p, sc = env.params, env.scenario
    dist, _ = _distances(series["pose"], p)
    steps = np.linalg.norm(np.diff(series["formation"], axis=0), axis=2) if len(series["formation"]) > 1 else np.zeros((1, 1))
    step_bound = max(0.715 * math.sqrt(2) * env.dt, sc.sfr_tolerance)  # |f'| <= sqrt(2) * 0.715, or the snap
    # the targets' velocities (eq. (3)-(4) with the SFR rates) are clipped by nothing: these claims can fail
    vt, wt = series["target_velocity"][..., 0], series["target_velocity"][..., 1]
    v_t_max = float(np.abs(vt).max())
    turning = np.abs(wt) > 1e-9
    r_t_min = float((np.abs(vt[turning]) / np.abs(wt[turning])).min()) if turning.any() else math.inf
    done = [e for e in series["events"] if e["end_step"] is not None]
    kinds = {(e["from"], e["to"]) for e in done}
    held = _held_error(series)
    reconf_err = _reconfiguring_error(series)
    lim = p.actuator
    change = _command_change(series)  # the largest per-step change of the expert's commands / the actuator's
    v_L, r_L = _leader_motion(series)
    leader_lim = fm.leader_limits(list(sc.formations.values()), p.v_max, p.r_c_min)  # the paper's eq. (29)-(30)
    # (name, the paper's statement, measured, unit, bound, sense: the claim holds when measured <= / < / >= / == bound)
    out = [
        ("no_collision", "no collision among the vehicles (the leader included) or with the obstacle",
         int(np.sum(series["collision"])), "steps with a contact", 0, "=="),
        ("distance_above_minimum", f"inter-vehicle distance always above the authorised minimum d_T_min = {sc.d_min} m",
         float(dist.min()), "m (closest footprint centres)", sc.d_min, ">="),
        ("target_speed_within_v_max", f"leader limits keep every target attainable, eq. (21): |v_Ti| <= v_max = {p.v_max} m/s",
         v_t_max, "m/s (largest |v_T|)", p.v_max, "<="),
        ("target_radius_within_r_c_min", f"leader limits keep every target attainable, eq. (22): |v_Ti / omega_Ti| >= r_c_min = {p.r_c_min} m",
         r_t_min, "m (tightest target turning radius)", p.r_c_min, ">="),
        ("smooth_formation", "smooth f_i(t): no step moves a target by more than the SFR's rate allows "
         f"(|h_i'|, |l_i'| <= 0.715 m/s) or the {sc.sfr_tolerance} m completion snap",
         float(steps.max()), "m (largest per-step change of f_i)", step_bound, "<="),
        ("both_shapes_reached_and_kept", "formation reached and kept in both shapes (triangle -> line -> triangle)",
         held if {("triangle", "line"), ("line", "triangle")} <= kinds else math.inf,
         "m (mean tracking error while a shape is held, after settling; inf: a shape never reached)", 0.25, "<="),
        ("converges_while_reconfiguring", "the followers keep converging to their targets during the reconfigurations",
         reconf_err, "m (largest tracking error while the SFR runs, after the first 10 s)", 0.5, "<="),
        ("commands_smooth", f"smooth commands: per-step changes of the expert's own v and gamma inside the actuator "
         f"limits ({lim.max_accel} m/s^2, {lim.max_steer_rate} rad/s), never at their edge (the rate action clips there), "
         "after the first command from rest",
         change, "(largest per-step change / the limit's per-step change, worst of v and gamma)", 1.0, "<"),
        ("leader_within_eq29_30", f"the leader's motion within its limits: speed <= v_L_max = {leader_lim.v_max:.3f} m/s (eq. (29), "
         f"corrected) and turning radius >= r_cL_min = {leader_lim.r_c_min:.2f} m (eq. (30)), measured from its recorded poses",
         max(v_L / leader_lim.v_max, leader_lim.r_c_min / r_L), "(largest of speed / v_L_max and r_cL_min / radius)", 1.0, "<="),
    ]
    return [claim(*row) for row in out]


def claim(name: str, text: str, measured, unit: str, bound, sense: str) -> dict:
    """One claim's record: the statement, the measured figure, its bound, pass or fail, and the margin:
    the relative slack (bound - measured) / bound for "<=" and "<", (measured - bound) / bound for ">=" (negative:
    the claim fails by that much; None for a count that must equal its bound)."""
    ok = {"<=": measured <= bound + 1e-9 * abs(bound), "<": measured < bound - 1e-9 * abs(bound),
          ">=": measured >= bound - 1e-9 * abs(bound), "==": measured == bound}[sense]
    margin = None
    if sense != "==" and bound != 0 and math.isfinite(measured):
        margin = float((bound - measured) / abs(bound) if sense in ("<=", "<") else (measured - bound) / abs(bound))
    return {"claim": name, "paper": text, "measured": measured, "bound": bound, "sense": sense, "unit": unit,
            "margin": margin, "pass": bool(ok)}


def measured(series: dict) -> dict:
    """The figures the README's "Measured" paragraph quotes, from one run (``measured.json``; a test checks
    that the README still says them)."""
    env = series["env"]
    dist, _ = _distances(series["pose"], env.params)
    err, t = series["error"], series["t"]
    settle = []
    for e in series["events"]:
        F = series["formation"][e["start_step"]:]
        target = env.scenario.formations[e["to"]]
        gap = np.linalg.norm((F - target).reshape(len(F), -1), axis=1)
        below = np.flatnonzero(gap <= 0.05 * gap[0]) if len(gap) and gap[0] > 0 else np.array([])
        settle.append(float(below[0] * env.dt) if len(below) else math.nan)
    cmd = np.asarray(series["command"])
    d = np.abs(np.diff(cmd, axis=0)) if len(cmd) > 1 else np.zeros((1, 1, 2))
    return {
        "contacts": int(np.sum(series["collision"])),
        "min_vehicle_distance_m": float(dist.min()),
        "max_tracking_error_after_10s_m": float(err[t > 10.0].max()) if (t > 10.0).any() else math.nan,
        "max_tracking_error_reconfiguring_m": _reconfiguring_error(series),
        "max_speed_change_per_step_m_s": float(d[..., 0].max()),
        "max_steering_change_per_step_rad": float(d[..., 1].max()),
        "mean_tracking_error_m": float(err[1:].mean()) if len(err) > 1 else math.nan,
        "settling_times_s": settle,
    }


def _reconfiguring_error(series: dict) -> float:
    """Largest tracking error over the steps where a reconfiguration runs, from 10 s on."""
    keep = np.asarray(series["reconfiguring"]) & (series["t"] >= 10.0)
    return float(series["error"][keep].max()) if keep.any() else math.nan


def _command_change(series: dict) -> float:
    """The largest per-step change of the expert's commands (after its first) relative to the actuator's
    per-step bound, worst of speed and steering (nan if the limits are off)."""
    env = series["env"]
    lim, dt = env.params.actuator, env.dt
    cmd = np.asarray(series["command"])  # (T, N, 2)
    if lim.max_accel is None or lim.max_steer_rate is None or len(cmd) < 2:
        return math.nan
    d = np.abs(np.diff(cmd, axis=0))
    return float(max(d[..., 0].max() / (lim.max_accel * dt), d[..., 1].max() / (lim.max_steer_rate * dt)))


def _leader_motion(series: dict) -> tuple[float, float]:
    """The leader's largest speed [m/s] and tightest turning radius [m], from its recorded poses (each step
    an exact arc: chord c and heading change phi give the radius c / (2 sin(phi / 2)))."""
    from fleet_env.vehicle import wrap_angle

    pose = series["pose"][:, 0]
    dt = series["env"].dt
    chord = np.hypot(*np.diff(pose[:, :2], axis=0).T)
    phi = np.abs(wrap_angle(np.diff(pose[:, 2])))
    turning = (phi > 1e-9) & (chord > 1e-9)
    radius = chord[turning] / (2.0 * np.sin(phi[turning] / 2.0))
    arc = np.where(turning, 0.0, chord)
    arc[turning] = radius * phi[turning]
    return float(arc.max() / dt), float(radius.min()) if turning.any() else math.inf


def _held_error(series: dict) -> float:
    """Mean tracking error over the steps where no reconfiguration runs, from 10 s on."""
    running = np.zeros(len(series["t"]), dtype=bool)
    for e in series["events"]:
        end = e["end_step"] if e["end_step"] is not None else len(running)
        running[e["start_step"] : end + 1] = True
    keep = (~running) & (series["t"] >= 10.0)
    return float(series["error"][keep].mean()) if keep.any() else math.nan


def figures(series: dict, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon as MplPolygon

    from fleet_env.vehicle import footprints
    from fleet_env.world import Box, Circle

    env = series["env"]
    p, sc = env.params, env.scenario
    t, pose = series["t"], series["pose"]
    names = ["leader"] + [f"follower {i + 1}" for i in range(pose.shape[1] - 1)]
    colors = ["tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink"]
    paths = []

    fig, ax = plt.subplots(figsize=(7, 6))
    for ob in sc.scene.obstacles:
        if isinstance(ob, Circle):
            ax.add_patch(plt.Circle(ob.center, ob.radius, color="0.4"))
        else:
            ax.add_patch(MplPolygon(ob.vertices() if isinstance(ob, Box) else np.asarray(ob.vertices), color="0.4"))
    for i in range(pose.shape[1]):
        ax.plot(pose[:, i, 0], pose[:, i, 1], color=colors[i % len(colors)], label=names[i], lw=1.5)
    for k in np.linspace(0, len(t) - 1, 8).astype(int):
        for i, corners in enumerate(footprints(pose[k], p)):
            ax.add_patch(MplPolygon(corners, fill=False, ec=colors[i % len(colors)], lw=0.8))
        ax.plot(pose[k, :, 0], pose[k, :, 1], "k:", lw=0.6)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Fig. 12: trajectories with the SFR (snapshots of the formation)")
    ax.legend(loc="upper left")
    paths.append(_save(fig, out / "fig12_trajectories.png"))

    dist, pairs = _distances(pose, p)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for k, (i, j) in enumerate(pairs):
        ax.plot(t, dist[:, k], label=f"{names[i]} - {names[j]}")
    ax.axhline(sc.d_min, color="k", ls="--", label=f"d_T_min = {sc.d_min} m")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    ax.set_title("Fig. 13(a): inter-vehicle distances")
    ax.legend(fontsize=8)
    paths.append(_save(fig, out / "fig13a_distances.png"))

    F = series["formation"]
    fig, axes = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
    for i in range(F.shape[1]):
        axes[0].plot(t, F[:, i, 0], label=f"h_{i + 1}")
        axes[1].plot(t, F[:, i, 1], label=f"l_{i + 1}")
    axes[0].set_ylabel("h_i [m]")
    axes[1].set_ylabel("l_i [m]")
    axes[1].set_xlabel("t [s]")
    axes[0].set_title("Fig. 13(b): formation coordinates f_i = (h_i, l_i)")
    for a in axes:
        a.legend(fontsize=8)
    paths.append(_save(fig, out / "fig13b_formation.png"))

    fig, axes = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
    for i in range(pose.shape[1]):
        axes[0].plot(t, series["v"][:, i], color=colors[i % len(colors)], label=names[i])
        axes[1].plot(t, np.degrees(series["gamma"][:, i]), color=colors[i % len(colors)], label=names[i])
    axes[0].axhline(p.v_max, color="k", ls="--", label="v_max")
    for sgn in (1, -1):
        axes[1].axhline(sgn * math.degrees(p.gamma_max), color="k", ls="--")
    axes[0].set_ylabel("v [m/s]")
    axes[1].set_ylabel("gamma [deg]")
    axes[1].set_xlabel("t [s]")
    axes[0].set_title(f"Fig. 13(c): commands (limits: v_max = {p.v_max} m/s, r_c_min = {p.r_c_min} m)")
    axes[0].legend(fontsize=8)
    paths.append(_save(fig, out / "fig13c_commands.png"))

    ts = np.linspace(0.0, 10.0, 401)
    E0 = FIG9_TO - FIG9_FROM
    Fs = np.stack([FIG9_TO - fm.propagate(FIG9_A, E0, tt) for tt in ts])
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
    for i in range(2):
        axes[0].plot(ts, Fs[:, i, 0], label=f"h_{i + 1}")
        axes[0].plot(ts, Fs[:, i, 1], "--", label=f"l_{i + 1}")
    axes[0].set_xlabel("t [s]")
    axes[0].set_ylabel("[m]")
    axes[0].set_title("Fig. 9(b): f_i(t), m_12 = %.0f" % fm.pair_coefficient(FIG9_A))
    axes[0].legend(fontsize=8)
    axes[1].plot(ts, np.linalg.norm(Fs[:, 0] - Fs[:, 1], axis=1), label="|f_1 - f_2|")
    axes[1].axhline(FIG9_D_MIN, color="k", ls="--", label=f"d_T_min = {FIG9_D_MIN} m")
    axes[1].set_xlabel("t [s]")
    axes[1].set_ylabel("[m]")
    axes[1].set_title("Fig. 9(c): inter-target distance")
    axes[1].legend(fontsize=8)
    paths.append(_save(fig, out / "fig9_sfr.png"))
    return paths


def _save(fig, path: Path) -> Path:
    import io

    import matplotlib.pyplot as plt

    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, dpi=110, format="png")
    write_atomic(path, buf.getvalue())

    plt.close(fig)
    return path


def reproduce(out: str | Path, max_steps: int | None = None) -> tuple[list[dict], list[Path]]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    series = run_paper(max_steps)
    result = claims(series)
    cert = fm.certify(FIG9_A, FIG9_FROM, FIG9_TO, FIG9_D_MIN, leader=False)
    result.append(claim("fig9_pair_safe", "the Fig. 9 gains keep the two targets >= d_T_min = 0.5 m apart",
                        cert.min_distance, "m (closest approach, exact trajectory)", FIG9_D_MIN, ">="))
    paths = figures(series, out)
    write_atomic(out / "claims.json", json.dumps({"steps": int(len(series["t"]) - 1), "claims": result}, indent=2))
    write_atomic(out / "measured.json", json.dumps(measured(series), indent=2))
    return result, paths
