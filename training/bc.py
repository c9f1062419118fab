"""Behaviour cloning from the expert, with DAgger rounds, on one scenario or a mixture (``fleet-env train bc``).

Demonstrations: the oracle expert (without its noise filter: :data:`NOISE_FILTER`) drives ``episodes``
episodes of every seeded part of the mixture (on training seeds, :func:`training.mixture.episode_seed`);
a fixed layout without noise (``paper``, ``corridor``, ``slalom``, ``curves`` under the ideal conditions)
gives the same episode for every seed, so it is recorded once per round. Every follower's (observation,
expert action) pair is a sample. Saved as ``demos.npz`` (arrays ``obs`` (M, D) float32, ``actions``
(M, 2) float32, ``episode`` (M,) the seed, ``agent`` (M,) the follower index, ``part`` (M,) the mixture
part, ``round`` (M,) 0 for the expert's episodes, r for DAgger round r).

The network is SB3's PPO ``MlpPolicy`` (same as ``training.ppo``), trained by regression of its mean action
on the expert's, on observations scaled with the statistics of the expert's own demonstrations (round 0;
DAgger rounds keep that scaling) and the std floor of
:data:`training.common.OBS_STD_FLOOR` (saved as a VecNormalize, so ``fleet-env train ppo --init-from`` can
fine-tune it). DAgger: the learner drives, the expert labels, the new samples join the data and the
network is trained again. Episodes of a part run together in a vector env (up to :data:`CHUNK` at a time),
the chunks in ``workers`` processes; results do not depend on their number.
"""

from __future__ import annotations

import io
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from fleet_env._files import signals_deferred, write_atomic
from fleet_env._progress import Progress, run_tasks
from fleet_env._validate import UsageError
from training import mixture, run_folder
from training.common import POLICY_KWARGS, LearnedPolicy, make_vec_env, save_run
from training.model_files import MAX_LAYERS, MAX_WIDTH, widths_ok

#: The policy network's hidden layer widths (``--net``): wider than PPO's 128 x 128, because BC's
#: tracking error on held-out layouts fell with width at the same data (random N=4, 20 expert episodes,
#: 8 held-out: 1.53x the expert at 128 x 128 and 20 epochs, 1.30x at 256 x 256 and 40 epochs, 1.24x at
#: 512 x 512 and 40 epochs: width and epochs changed together; docs/training.md).
NET = (256, 256)


#: Whether the labelling expert filters the link's and localisation's noise (``ExpertPolicy(noise_filter=...)``).
#: Off: the label is the expert's law on the observation as received (its prediction over the broadcast's
#: age kept), which the network sees. The filter's estimate carries the noise of earlier steps, which a
#: network of one observation cannot know: on random N=1 under the four conditions
#: (``benchmarks/bc_labels.py``: 8 expert episodes + 2 DAgger rounds of 4 per condition, 12 evaluation-seed
#: episodes each), BC on the filtered labels was 1.30x / 1.07x / 1.33x / 0.87x the (filtering) expert on the
#: ideal link / latency / packet loss / localisation noise, on these labels 0.98x / 0.98x / 1.04x / 1.04x.
NOISE_FILTER = False


def deterministic(env) -> bool:
    """Whether every reset of ``env`` gives the same episode under a deterministic policy: a fixed layout,
    the ideal link and localisation, and a noise-free lidar."""
    c = env.config
    return not env.seeded_layout and c.conditions.ideal_link and c.conditions.ideal_localisation and c.observation.lidar.noise_std == 0


#: The most episodes of one part recorded together in one vector env (one task of ``run_tasks``): 256 at
#: once recorded 82k samples/s on random:3 here (2-core x86_64), 32 at once 25k.
CHUNK = 256


def _episodes(task) -> dict:
    """Labelled episodes of one part, all at once in a vector env: (part index, env kwargs, seeds, driver
    run folder or None, round, the expert's ``noise_filter``). Samples come out in the order of the seeds,
    then steps, then followers."""
    import fleet_env
    from fleet_env.control.expert import ExpertPolicy

    part, kwargs, seeds, driver_path, rnd, noise_filter = task
    driver = None
    if driver_path is not None:
        import torch

        torch.set_num_threads(1)
        driver = LearnedPolicy(None, driver_path)
    venv = fleet_env.vector_env(len(seeds), autoreset=False, **kwargs)  # (an ended copy is not reset: no layout built for nothing)
    expert = ExpertPolicy(venv, "oracle", noise_filter=noise_filter)
    obs, infos = venv.reset(seed=list(seeds))
    live = np.ones(len(seeds), dtype=bool)  # still in its (recorded) episode
    rows, t = [], 0
    while live.any():
        label = expert.act(obs, infos)
        ids = np.flatnonzero(live)
        rows.append((ids, t, obs[ids], label[ids]))
        obs, _, _, _, infos = venv.step(label if driver is None else driver.act(obs, infos))
        live &= ~venv.done
        t += 1
    n_f = venv.n_followers
    copy = np.concatenate([np.repeat(ids, n_f) for ids, _, _, _ in rows])
    step = np.concatenate([np.full(len(ids) * n_f, t) for ids, t, _, _ in rows])
    agent = np.concatenate([np.tile(np.arange(n_f), len(ids)) for ids, _, _, _ in rows])
    order = np.lexsort((agent, step, copy))  # episode by episode, as one env would have played them
    o = np.concatenate([x.reshape(-1, x.shape[-1]) for _, _, x, _ in rows])[order]
    a = np.concatenate([y.reshape(-1, 2) for _, _, _, y in rows])[order]
    m = len(o)
    return {"obs": o.astype(np.float32), "actions": a.astype(np.float32), "episode": np.asarray(seeds)[copy[order]],
            "agent": agent[order], "part": np.full(m, part), "round": np.full(m, rnd)}


def plan(parts: list, episodes: int, seed: int, first_episode: int = 0) -> list[tuple[int, dict, int]]:
    """(part index, env kwargs, seed) of the episodes to record: ``episodes`` per seeded part, on its
    training seeds from episode ``first_episode`` on; one for a deterministic part."""
    import fleet_env

    tasks = []
    for p, part in enumerate(parts):
        once = deterministic(fleet_env.parallel_env(**part.kwargs))
        for j in range(1 if once else episodes):
            tasks.append((p, part.kwargs, mixture.episode_seed(seed, p, len(parts), first_episode + j)))
    return tasks


def record(parts: list, episodes: int, seed: int = 0, driver: str | Path | None = None, rnd: int = 0,
           first_episode: int = 0, workers: int = 1, progress: bool = True, noise_filter: bool = NOISE_FILTER) -> dict:
    """Expert-labelled samples of the planned episodes, up to :data:`CHUNK` of a part at a time in one
    vector env (fewer where that leaves a worker idle); ``driver`` (a saved run folder) acts instead of the
    expert when given (DAgger round ``rnd``)."""
    planned = plan(parts, episodes, seed, first_episode)
    tasks = []
    for p in range(len(parts)):
        mine = [t for t in planned if t[0] == p]
        size = max(1, min(CHUNK, -(-len(mine) // max(1, workers))))
        for k in range(0, len(mine), size):
            chunk = mine[k : k + size]
            tasks.append((p, chunk[0][1], [t[2] for t in chunk], None if driver is None else str(driver), rnd, noise_filter))
    out = run_tasks(_episodes, tasks, workers, "expert episodes" if driver is None else f"DAgger round {rnd}", progress)
    return {k: np.concatenate([o[k] for o in out]) for k in out[0]}


def _fit(model, obs_norm: np.ndarray, actions: np.ndarray, epochs: int, batch: int, lr: float, seed: int, label: str, progress: bool) -> list[float]:
    import torch

    policy = model.policy
    opt = torch.optim.Adam(policy.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(1, epochs))
    x, y = torch.as_tensor(obs_norm), torch.as_tensor(actions)
    gen = torch.Generator().manual_seed(seed)
    losses = []
    bar = Progress(epochs, label) if progress else None
    for _ in range(epochs):
        perm = torch.randperm(len(x), generator=gen)
        total = 0.0
        for s in range(0, len(x), batch):
            idx = perm[s : s + batch]
            mean = policy.get_distribution(x[idx]).distribution.mean
            loss = torch.mean((mean - y[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        sched.step()
        losses.append(total / len(x))
        bar and bar.update(note=f"loss {losses[-1]:.5f}")
    bar and bar.close()
    return losses


def _train(parts, scenario, episodes, epochs, dagger, dagger_episodes, seed, batch_size, learning_rate, workers, progress, dataset,
           scratch: Path, env_kwargs: dict, net: list[int], noise_filter: bool):
    """The rounds of :func:`train_bc`: (data, the floored VecNormalize, the model, each round's losses)."""
    from stable_baselines3 import PPO

    if dataset is not None:
        from training.datasets import load_minari

        data = load_minari(dataset)
    else:
        data = record(parts, episodes, seed, workers=workers, progress=progress, noise_filter=noise_filter)
    vec = make_vec_env(scenario, len(parts), **env_kwargs)  # for the spaces and the scaling statistics
    if data["obs"].shape[1:] != vec.observation_space.shape:
        raise UsageError(f"the dataset's observations have shape {data['obs'].shape[1:]}, the scenario's {vec.observation_space.shape}")
    vec.obs_rms.mean = data["obs"].mean(axis=0).astype(np.float64)
    vec.obs_rms.var = data["obs"].var(axis=0).astype(np.float64)
    vec.obs_rms.count = len(data["obs"])
    vec.training = False
    arch = {"pi": list(net), "vf": list(POLICY_KWARGS["net_arch"]["vf"])}  # (the value head: unused by BC, PPO's for --init-from)
    model = PPO("MlpPolicy", vec, seed=seed, policy_kwargs={"net_arch": arch}, device="cpu", verbose=0)

    def fit(r):
        x = vec._normalize_obs(data["obs"], vec.obs_rms).astype(np.float32)
        return _fit(model, x, data["actions"], epochs, batch_size, learning_rate, seed + r, f"BC epochs (round {r})", progress)

    rounds = [fit(0)]
    for r in range(1, dagger + 1):
        driver = scratch / f"round-{r}"  # the learner of the round before drives (a temporary folder)
        save_run(model, vec, driver, {"algo": "bc"})
        more = record(parts, dagger_episodes, seed, driver, r, episodes + (r - 1) * dagger_episodes, workers, progress, noise_filter)
        data = {k: np.concatenate([data[k], more[k]]) for k in data}
        rounds.append(fit(r))
    return data, vec, model, rounds


def train_bc(
    scenario="paper",
    episodes: int = 10,
    out: str | Path = "out/train/bc",
    epochs: int = 30,
    dagger: int = 0,
    dagger_episodes: int = 4,
    seed: int = 0,
    batch_size: int = 256,
    learning_rate: float = 1e-3,
    max_steps: int | None = None,
    workers: int = 1,
    progress: bool = True,
    dataset: str | None = None,
    overwrite: bool = False,
    net: tuple[int, ...] = NET,
    noise_filter: bool = NOISE_FILTER,
    **env_kwargs,
) -> dict:
    """BC (+ ``dagger`` DAgger rounds) on ``scenario`` (one name or a mixture, :mod:`training.mixture`);
    returns the run's config, also saved as ``config.json`` beside the model. With ``dataset`` (a Minari
    dataset id, :mod:`training.datasets`) the first round's samples come from it instead of recording;
    ``scenario`` still gives the spaces and any DAgger rounds. Nothing is written into ``out`` before the
    end (the DAgger rounds' drivers live in a temporary folder); SIGINT / SIGTERM before then leave it as
    it was (:class:`training.run_folder.Interrupted`)."""
    import torch

    if max_steps:
        env_kwargs["max_steps"] = max_steps
    try:  # every check before any work
        for name, value in (("episodes", episodes), ("epochs", epochs), ("batch_size", batch_size), ("workers", workers)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if not isinstance(noise_filter, bool):
            raise ValueError(f"noise_filter must be True or False, got {noise_filter!r}")
        if not widths_ok(net) or not net:
            raise ValueError(f"net must be 1 to {MAX_LAYERS} layer widths, each an integer in [1, {MAX_WIDTH}], got {net!r}")
        if isinstance(dagger, bool) or not isinstance(dagger, int) or dagger < 0 or (dagger and dagger_episodes < 1):
            raise ValueError(f"dagger must be an integer >= 0 and dagger_episodes >= 1, got {dagger!r}, {dagger_episodes!r}")
        parts = mixture.parse(scenario, **env_kwargs)
        out = run_folder.claim(out, "bc", overwrite)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    t0 = time.perf_counter()
    torch.manual_seed(seed)
    scratch = Path(tempfile.mkdtemp(prefix="fleet-bc-"))  # the DAgger rounds' drivers
    try:
        with run_folder.RaiseOnTerm():
            data, vec, model, rounds = _train(parts, scenario, episodes, epochs, dagger, dagger_episodes, seed, batch_size, learning_rate,
                                              workers, progress, dataset, scratch, env_kwargs, list(net), noise_filter)
    except KeyboardInterrupt:
        raise run_folder.Interrupted(f"interrupted before the end: nothing was written into {out}") from None
    finally:
        with signals_deferred():  # (a second Ctrl-C does not leave the folder half removed)
            shutil.rmtree(scratch, ignore_errors=True)  # our own temporary folder
    config = {"algo": "bc", "scenario": mixture.label(parts), "dataset": dataset, "episodes": episodes, "epochs": epochs, "dagger": dagger,
              "dagger_episodes": dagger_episodes, "net": list(net), "noise_filter": noise_filter, "seed": seed, "samples": int(len(data["obs"])),
              "loss_first": rounds[0][0], "loss_last": rounds[-1][-1], "losses": rounds,
              "env_kwargs": env_kwargs, "seconds": time.perf_counter() - t0}
    out.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.savez_compressed(buf, **data)
    with signals_deferred():  # the demonstrations, the model and its config replace the old ones together
        write_atomic(out / "demos.npz", buf.getvalue())
        save_run(model, vec, out, config)
    vec.close()
    return config
