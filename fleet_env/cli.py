"""The ``fleet-env`` command line."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from fleet_env._files import output_folder, write_atomic
from fleet_env._progress import Progress as _Progress
from fleet_env._validate import UsageError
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


#: The demo's default seed per scenario (others: 0): random seed 5 narrows its 3 followers to a line for an
#: obstacle on the route and restores the nominal shape after it.
DEMO_SEEDS = {"random": 5}


def _demo(args) -> int:
    import json
    import os
    from pathlib import Path

    import fleet_env
    from fleet_env.metrics import format_table, json_ready
    from fleet_env.rollout import make_policy, run_episode

    if args.seed is None:
        args.seed = DEMO_SEEDS.get(args.scenario, 0)
    if args.out is None:  # each scenario's demo in its own folder: another scenario never replaces the paper's
        args.out = "out/demo" if args.scenario == "paper" else f"out/demo-{args.scenario}"
    overrides = {}
    if args.followers is not None:
        overrides["scenario_options"] = {"n_followers": args.followers}
    if args.max_steps is not None:
        overrides["max_steps"] = args.max_steps
    gif = not args.no_gif
    if gif or args.render:
        try:
            import pygame  # noqa: F401
            import PIL  # noqa: F401
        except ImportError:
            print("the GIF and --render need the render extra: pip install 'fleet-env[render]' (or use --no-gif)", file=sys.stderr)
            return 2
        if not args.render:
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    try:
        output_folder(args.out)  # before the episode, not after it
        env = fleet_env.parallel_env(args.scenario, render_mode="rgb_array" if (gif or args.render) else None, **overrides)
    except ValueError as exc:
        print(f"fleet-env demo: {exc}", file=sys.stderr)
        return 2
    policy = make_policy("expert" if args.perception == "oracle" else "expert-lidar", env)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    window, every, progress = [None], args.gif_every, []
    stream = None
    if gif:  # frames go into the file as they are made (one frame in memory), renamed onto episode.gif at the end
        from fleet_env._gif import GifStream
        from fleet_env.render import COLOURS

        try:
            stream = GifStream(out / "episode.gif", int(1000 * env.dt * every / args.gif_speed), COLOURS)
        except ValueError as exc:
            print(f"fleet-env demo: --gif-every / --gif-speed: {exc}", file=sys.stderr)
            return 2

    def on_step(actions, step_out):
        if not progress:  # the horizon is known once the episode has been reset
            progress.append(_Progress(env.max_steps, f"{args.scenario} seed {args.seed}"))
        progress[0].update()
        step = env.step_count
        if (gif and step % every == 0) or args.render:
            frame = env.render()
            if gif and step % every == 0:
                stream.add(frame)
            if args.render:
                window[0] = _show(frame, window[0], env.metadata["render_fps"])

    try:
        rec = run_episode(env, policy, args.seed, on_step)
    except BaseException:
        if stream is not None:
            stream.abort()  # the previous GIF stays as it was
        raise
    if progress:
        progress[0].close()
    summary = rec.summary()
    summary["scenario"] = args.scenario
    summary["seed"] = args.seed
    summary["perception"] = args.perception
    print(format_table(summary))
    write_atomic(out / "metrics.json", json.dumps(json_ready(summary), indent=2, allow_nan=False))
    print(f"wrote {out / 'metrics.json'}")
    if stream is not None and stream.frames:
        print(f"wrote {stream.close()} ({stream.frames} frames)")
    elif stream is not None:
        stream.abort()
        print(f"no GIF written: the episode ended before step {every}, the first frame --gif-every {every} keeps")
    env.close()
    return 0


def _train(args) -> int:
    import json

    try:
        if args.algo != "rllib":  # RLlib brings its own learner (and venv: the rllib extra)
            import stable_baselines3  # noqa: F401
    except ImportError:
        print("training needs the train extra: pip install torch==2.13.0 'fleet-env[train]'", file=sys.stderr)
        return 2
    if getattr(args, "threads", None) is not None:
        import torch

        torch.set_num_threads(args.threads)
    from training.run_folder import Interrupted

    try:
        if args.algo == "rllib":
            from training.rllib import train_rllib

            config = train_rllib(args.scenario, args.iterations, args.out, args.env_runners, args.address, args.seed,
                                 args.train_batch, args.max_steps, overwrite=args.overwrite, runner_resources=dict(args.runner_resource or []))
        elif args.algo == "ppo":
            from training.ppo import train_ppo

            config = train_ppo(args.scenario, args.timesteps, args.out, args.copies, args.workers, args.seed, args.init_from,
                               args.eval_every, n_steps=args.n_steps, batch_size=args.batch_size, n_epochs=args.n_epochs,
                               learning_rate=args.lr, ent_coef=args.ent_coef, init_std=args.init_std, critic_warmup=args.critic_warmup,
                               warmup_lr=args.warmup_lr, bc_steps=args.bc_steps, bc_lr=args.bc_lr, overwrite=args.overwrite,
                               resume=args.resume, **_env_options(args))
        else:
            from training.bc import train_bc

            config = train_bc(args.scenario, args.episodes, args.out, args.epochs, args.dagger, args.dagger_episodes,
                              seed=args.seed, batch_size=args.batch_size, learning_rate=args.lr, workers=args.workers,
                              dataset=args.dataset, overwrite=args.overwrite, **({'net': args.net} if args.net else {}), **_env_options(args))
            config.pop("losses", None)
    except UsageError as exc:
        print(f"fleet-env train {args.algo}: {exc}", file=sys.stderr)
        return 2
    except Interrupted as exc:
        print(f"fleet-env train {args.algo}: {exc}", file=sys.stderr)
        return 130
    print(json.dumps(config, indent=2, default=str))
    print(f"saved {args.out}" + (f" (benchmark it as rllib:{args.out})" if args.algo == "rllib" else ""))
    return 0


def _record(args) -> int:
    from training.datasets import record_minari

    try:
        ds = record_minari(args.dataset_id, args.scenario, args.episodes, args.seed, args.max_steps)
    except UsageError as exc:
        print(f"fleet-env record: {exc}", file=sys.stderr)
        return 2
    print(f"recorded {ds.total_episodes} episodes, {ds.total_steps} steps as the Minari dataset {args.dataset_id!r}")
    return 0


def _reproduce(args) -> int:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        print("reproduce needs matplotlib: pip install 'fleet-env[plot]'", file=sys.stderr)
        return 2
    from fleet_env.reproduce import reproduce

    try:
        output_folder(args.out)  # before the episode, not after it
    except UsageError as exc:
        print(f"fleet-env reproduce: {exc}", file=sys.stderr)
        return 2
    result, paths = reproduce(args.out, args.max_steps)
    width = max(len(c["claim"]) for c in result)
    for c in result:
        measured, bound = (f"{c[k]:.4g}" if isinstance(c[k], float) else str(c[k]) for k in ("measured", "bound"))
        margin = "" if c["margin"] is None else f", margin {100 * c['margin']:+.1f} %"
        print(f"{'PASS' if c['pass'] else 'FAIL'}  {c['claim']:<{width}}  {measured} (bound {c['sense']} {bound}{margin}) {c['unit']}")
    for path in paths:
        print(f"wrote {path}")
    print(f"wrote {Path(args.out) / 'claims.json'}")
    print(f"wrote {Path(args.out) / 'measured.json'}")
    return 0 if all(c["pass"] for c in result) else 1


def _convert(args) -> int:
    try:
        from training.model_files import ModelFileError, convert_legacy
    except ImportError:
        print("convert-model needs the train extra: pip install torch==2.13.0 'fleet-env[train]'", file=sys.stderr)
        return 2
    try:
        out = Path(args.out or args.path)
        output_folder(out)
        convert_legacy(args.path, out, args.algo, overwrite=args.overwrite)
    except (ModelFileError, UsageError, OSError) as exc:
        print(f"fleet-env convert-model: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out / 'model.json'} and {out / 'policy.safetensors'} (the old model.zip / vecnormalize.pkl are left as they were)")
    return 0


def _show(frame, window, fps):
    import pygame

    if window is None:
        pygame.display.init()
        window = (pygame.display.set_mode((frame.shape[1], frame.shape[0])), pygame.time.Clock())
    surf = pygame.surfarray.make_surface(np.transpose(frame, (1, 0, 2)))
    window[0].blit(surf, (0, 0))
    pygame.event.pump()
    pygame.display.flip()
    window[1].tick(fps)
    return window


def _env_options(args) -> dict:
    """The env keyword arguments of ``train``'s options (only those given: a resumed run keeps its own)."""
    out = {} if args.max_steps is None else {"max_steps": args.max_steps}
    if getattr(args, "action_mode", None) is not None:
        out["action"] = {"mode": args.action_mode}
    return out


def _train_options(parser, out: str) -> None:
    """The options every ``train`` algorithm has."""
    parser.add_argument("--scenario", default="standard", help="scenario or mixture: NAME, NAME:N (random with N followers), "
                        "comma- or semicolon-separated parts (paper,random:2,random:4,random:6,corridor,slalom,curves), a suite name "
                        "(standard) or 'all'; a suite's name among other parts stands for its parts ('all; lane boxes, no narrow')")
    parser.add_argument("--threads", type=_positive(int), default=None, help="torch threads (default: torch's own choice)")
    parser.add_argument("--max-steps", type=_positive(int), default=None, help="cut every episode after this many steps (default: each scenario's horizon)")
    parser.add_argument("--action-mode", choices=["rate", "absolute"], default=None, help="the env's action mapping (fleet_env.actions; default rate)")
    parser.add_argument("--out", default=out, help="run folder: new, empty or an earlier run of this command")
    parser.add_argument("--overwrite", action="store_true", help="write into a non-empty --out that holds no earlier run of this "
                        "command (nothing in it is deleted; files of the run's names are replaced)")


def _positive(kind):
    """An argparse type: a finite number of ``kind`` > 0 (argparse names the option in its error)."""
    return _number(kind, 0, strict=True)


def _widths(text: str) -> tuple[int, ...]:
    """An argparse type: comma-separated positive layer widths ("256,256")."""
    try:
        widths = tuple(int(w) for w in text.split(","))
    except ValueError:
        widths = ()
    if not widths or min(widths) < 1:
        raise argparse.ArgumentTypeError(f"expected comma-separated positive integers such as 256,256, got {text!r}")
    return widths


def _at_least(minimum, kind=int):
    """An argparse type: a finite number of ``kind`` >= ``minimum`` (argparse names the option in its error)."""
    return _number(kind, minimum, strict=False)


def _number(kind, bound, strict: bool):
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        if not math.isfinite(value) or not (value > bound if strict else value >= bound):
            raise argparse.ArgumentTypeError(f"must be {'>' if strict else '>='} {bound}, got {text}")
        return value

    parse.__name__ = kind.__name__
    return parse


def _resource(text: str) -> tuple[str, float]:
    """An argparse type: NAME=AMOUNT, a custom Ray resource and a positive amount."""
    name, sep, amount = text.partition("=")
    try:
        value = float(amount)
    except ValueError:
        value = math.nan
    if not (sep and name and math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be NAME=AMOUNT with a positive amount, got {text!r}")
    return name, value


class _DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Appends "(default: X)" to an option's help unless X is None (those say their default in words)."""

    def _get_help_string(self, action):
        return action.help if action.default in (None, False) else super()._get_help_string(action)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fleet-env", description="fleet_env command line")
    parser.add_argument("--version", action="version", version=f"fleet-env {__version__}")
    sub = parser.add_subparsers(dest="command")
    demo = sub.add_parser("demo", help="run the expert on a scenario: metrics table, GIF and JSON")
    from fleet_env.scenarios import SCENARIOS

    demo.add_argument("--scenario", default="paper", help=f"scenario name: {', '.join(SCENARIOS)} (default paper)")
    demo.add_argument("--seed", type=_at_least(0), default=None, help="reset seed (default: " + ", ".join(f"{k} {v}" for k, v in DEMO_SEEDS.items()) + ", a layout with a reconfiguration around an obstacle; 0 for the others)")
    demo.add_argument("--followers", type=_positive(int), default=None, help="number of followers (random scenario)")
    demo.add_argument("--perception", choices=["oracle", "lidar"], default="oracle", help="expert perception")
    demo.add_argument("--max-steps", type=_positive(int), default=None, help="cut the episode after this many steps")
    demo.add_argument("--render", action="store_true", help="show the episode in a window while it runs")
    demo.add_argument("--no-gif", action="store_true", help="do not write the GIF")
    demo.add_argument("--gif-every", type=_positive(int), default=5, help="keep every k-th frame in the GIF (default 5)")
    demo.add_argument("--gif-speed", type=_positive(float), default=2.0, help="GIF playback speed-up (default 2)")
    demo.add_argument("--out", default=None, help="output folder (default out/demo for paper, out/demo-SCENARIO for the others)")
    bench = sub.add_parser("benchmark", help="benchmark policies on a held-out suite (markdown, CSV, JSON)")
    from fleet_env.rollout import policy_names

    bench.add_argument("--policy", action="append", default=None, help=f"policy name (repeatable; default expert): {', '.join(policy_names())} "
                       "(bc: and ppo: models are data; rllib: checkpoints are pickles, which can run code: load them only from a trusted source)")
    from fleet_env.suites import SUITES

    bench.add_argument("--suite", default="standard", help=f"suite: {', '.join(SUITES)} (tiny: a smoke test of the machinery, too short to compare policies; default standard)")
    bench.add_argument("--scenario", action="append", default=None, help="run only this cell of the suite (label such as 'random N=4', or scenario name; repeatable)")
    bench.add_argument("--episodes", type=_positive(int), default=3, help="episodes per policy x scenario x condition (default 3)")
    bench.add_argument("--workers", type=_positive(int), default=2, help="worker processes (default 2)")
    bench.add_argument("--out", default="out/benchmark", help="output folder (default out/benchmark)")
    train = sub.add_parser("train", help="train learned followers (needs the train extra)")
    algos = train.add_subparsers(dest="algo", required=True)
    fmt = _DefaultsFormatter
    ppo = algos.add_parser("ppo", help="PPO with parameter sharing", formatter_class=fmt)
    ppo.add_argument("--timesteps", type=_positive(int), default=None, help="transitions (rows x steps; default 200000; with --resume: the run's own total)")
    ppo.add_argument("--copies", type=_positive(int), default=None, help="env copies (default: 2 per mixture part, at least 4)")
    ppo.add_argument("--workers", type=_at_least(0), default=0, help="worker processes for the copies (0 = in process)")
    ppo.add_argument("--seed", type=_at_least(0), default=0, help="seed of the network and of the copies' training seeds")
    ppo.add_argument("--init-from", default=None, help="a BC (or PPO) run folder to fine-tune")
    ppo.add_argument("--eval-every", type=_positive(int), default=50_000, help="transitions between evaluations (on evaluation seeds)")
    ppo.add_argument("--n-steps", type=_positive(int), default=256, help="rollout steps per row")
    ppo.add_argument("--batch-size", type=_positive(int), default=1024, help="minibatch size")
    ppo.add_argument("--n-epochs", type=_positive(int), default=5, help="epochs per rollout")
    ppo.add_argument("--lr", type=_at_least(0, float), default=3e-4, help="learning rate")
    ppo.add_argument("--ent-coef", type=_at_least(0, float), default=0.0, help="entropy bonus")
    ppo.add_argument("--init-std", type=_positive(float), default=None, help="initial exploration std (default 1; 0.1 with --init-from)")
    ppo.add_argument("--critic-warmup", type=_at_least(0), default=0, help="with --init-from: transitions with the actor frozen first")
    ppo.add_argument("--warmup-lr", type=_at_least(0, float), default=3e-4, help="learning rate of the critic warm-up")
    ppo.add_argument("--bc-steps", type=_at_least(0), default=0, help="with --init-from: BC regression steps on its demos.npz after every PPO update")
    ppo.add_argument("--bc-lr", type=_at_least(0, float), default=1e-4, help="learning rate of the BC term")
    ppo.add_argument("--resume", action="store_true", help="go on with the latest run in --out from its last checkpoint, with its settings")
    _train_options(ppo, "out/train/ppo")
    bc = algos.add_parser("bc", help="behaviour cloning from the expert (optional DAgger)", formatter_class=fmt)
    bc.add_argument("--episodes", type=_positive(int), default=10, help="expert episodes per seeded part (a fixed, noise-free layout is recorded once)")
    bc.add_argument("--epochs", type=_positive(int), default=30, help="training epochs per round")
    bc.add_argument("--dagger", type=_at_least(0), default=0, help="DAgger rounds")
    bc.add_argument("--dagger-episodes", type=_positive(int), default=4, help="learner-driven episodes per seeded part and round")
    bc.add_argument("--batch-size", type=_positive(int), default=256, help="minibatch size")
    bc.add_argument("--lr", type=_positive(float), default=1e-3, help="learning rate (cosine decay over each round)")
    bc.add_argument("--workers", type=_positive(int), default=1, help="processes recording episodes")
    bc.add_argument("--seed", type=_at_least(0), default=0, help="seed of the network and of the training seeds")
    bc.add_argument("--net", type=_widths, default=None, help="the policy network's hidden layer widths, comma-separated (default: training.bc.NET, 256,256)")
    bc.add_argument("--dataset", default=None, help="a Minari dataset id (fleet-env record) to learn from instead of recording")
    _train_options(bc, "out/train/bc")
    rl = algos.add_parser("rllib", help="RLlib PPO, one shared policy, on one machine or a Ray cluster (needs the rllib extra)", formatter_class=fmt)
    rl.add_argument("--scenario", default="paper", help="scenario name")
    rl.add_argument("--iterations", type=_positive(int), default=10, help="PPO iterations")
    rl.add_argument("--env-runners", type=_at_least(0), default=0, help="sampling processes (0: in the driver); on a cluster they spread over its nodes")
    rl.add_argument("--address", default=None, help="an existing Ray cluster ('auto' or HEAD:6379; default: a local Ray)")
    rl.add_argument("--runner-resource", action="append", type=_resource, default=None, metavar="NAME=AMOUNT",
                    help="a custom Ray resource each env runner needs (repeatable): places the env runners on the nodes started with it")
    rl.add_argument("--train-batch", type=_positive(int), default=2000, help="transitions per iteration")
    rl.add_argument("--seed", type=_at_least(0), default=0, help="seed")
    rl.add_argument("--max-steps", type=_positive(int), default=None, help="cut every episode after this many steps (default: the scenario's horizon)")
    rl.add_argument("--out", default="out/train/rllib", help="run folder (its checkpoint holds pickles: trusted use only)")
    rl.add_argument("--overwrite", action="store_true", help="write into a non-empty --out that holds no earlier rllib run (nothing is deleted)")
    rec = sub.add_parser("record", help="record expert demonstrations as a Minari dataset (needs the minari extra)")
    rec.add_argument("--dataset-id", required=True, help="Minari dataset id, namespace/name-vN (e.g. fleet/paper-expert-v0)")
    rec.add_argument("--scenario", default="paper", help="scenario name (default paper)")
    rec.add_argument("--episodes", type=_positive(int), default=10, help="episodes (reset seeds seed, seed + 1, ...; default 10)")
    rec.add_argument("--seed", type=_at_least(0), default=0, help="first reset seed (default 0)")
    rec.add_argument("--max-steps", type=_positive(int), default=None, help="cut every episode after this many steps")
    rep = sub.add_parser("reproduce", help="the paper's Sec. VI experiment: figures and checked claims")
    rep.add_argument("--out", default="out/reproduce", help="output folder (default out/reproduce)")
    rep.add_argument("--max-steps", type=_positive(int), default=None, help="cut the episode (default: the full scenario)")
    conv = sub.add_parser("convert-model", help="convert a trusted old model (model.zip + vecnormalize.pkl pickles) into safetensors + JSON")
    conv.add_argument("path", help="the old model's folder (only convert a model whose source you trust)")
    conv.add_argument("--out", default=None, help="where to write model.json and policy.safetensors (default: the same folder)")
    conv.add_argument("--algo", choices=["bc", "ppo"], default=None, help="bc or ppo (default: from the folder's config.json)")
    conv.add_argument("--overwrite", action="store_true", help="replace a model already in the --out folder")
    nums = sub.add_parser("paper-numbers", help="print the paper's numbers computed by the formation layer")
    nums.add_argument("--seconds", type=_positive(float), default=30.0, help="simulated time [s] (default 30)")
    args = parser.parse_args(argv)
    if args.command == "demo":
        return _demo(args)
    if args.command == "train":
        return _train(args)
    if args.command == "benchmark":
        from fleet_env.benchmark import main as bench_main

        return bench_main(args)
    if args.command == "reproduce":
        return _reproduce(args)
    if args.command == "record":
        return _record(args)
    if args.command == "convert-model":
        return _convert(args)
    if args.command == "paper-numbers":
        return _paper_numbers(args.seconds)
    parser.print_help()
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
