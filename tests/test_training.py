"""Training: BC fits the expert, a short run beats an untrained policy, save/load round trip, Follower-v4
with plain SB3 PPO, trained models in the benchmark."""

import gymnasium
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
from stable_baselines3 import PPO  # noqa: E402

import fleet_env  # noqa: E402
from baselines import make_policy  # noqa: E402
from fleet_env._validate import UsageError  # noqa: E402
from fleet_env.metrics import EpisodeRecorder  # noqa: E402
from training.bc import train_bc  # noqa: E402
from training.common import POLICY_KWARGS, LearnedPolicy, make_vec_env, save_run  # noqa: E402


@pytest.fixture(scope="module")
def bc_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bc")
    # one DAgger round: from plain BC the follower drifts off after an overshoot it never saw the expert correct
    config = train_bc("paper,random:2", episodes=2, epochs=60, out=out, max_steps=600, seed=0, progress=False, dagger=1, dagger_episodes=2)
    return out, config


def _tracking(policy, steps=400, seed=3):
    env = fleet_env.parallel_env("paper", max_steps=steps, termination={"end_on_collision": False})
    obs, infos = env.reset(seed=seed)
    rec = EpisodeRecorder(env)
    rec.reset(infos)
    while env.agents:
        obs, rewards, *_, infos = env.step(policy.act(obs, infos))
        rec.record(infos, rewards)
    return rec.summary()["fleet"]["mean_tracking_error"]


def test_bc_records_a_fixed_layout_once_and_fits_the_expert_actions(bc_run):
    out, config = bc_run
    data = np.load(out / "demos.npz")
    first = data["round"] == 0
    # paper is a fixed, noise-free layout: one episode; random:2 two episodes on distinct training seeds
    assert sorted(set(zip(data["part"][first].tolist(), data["episode"][first].tolist()))) == [(0, 0), (1, 1), (1, 3)]
    assert first.sum() == 3 * 600 * 2 and config["samples"] == len(data["obs"]) > first.sum()
    assert data["obs"].shape[1] == fleet_env.parallel_env("paper").observation_space("follower_0").shape[0]
    assert data["actions"].shape == (len(data["obs"]), 2) and np.abs(data["actions"]).max() <= 1.0
    assert config["loss_last"] < config["loss_first"] / 5  # (rate actions: the first epoch already fits their mean, ~0)


def test_bc_action_error_on_unseen_expert_data_is_small(bc_run):
    """On a whole expert episode of a layout the run never saw (turns, obstacles), the commands the learned
    actions give (from the same states) have an RMS error below 0.6 of the expert's commands' own spread,
    for speed and steering alike: a constant command scores 1.0 at best, an untrained network worse. (In
    command space: a rate action is mostly ~0, its few large values are the ramps.)"""
    from training.bc import _episodes

    out, _ = bc_run
    held_out = _episodes((0, {"scenario": "random", "scenario_options": {"n_followers": 2}}, [777], None, 0, False))
    policy = LearnedPolicy(None, out)
    pred = policy.act(held_out["obs"][None])[0]
    env = fleet_env.parallel_env("random", scenario_options={"n_followers": 2})
    own = env.observation_layout
    prev = [held_out["obs"][:, own[name]][:, 0].astype(float) for name in ("speed", "steering")]
    want = np.stack(env.action_map.commands(held_out["actions"], *prev), axis=-1)
    got = np.stack(env.action_map.commands(pred, *prev), axis=-1)
    rms = np.sqrt(np.mean((got - want) ** 2, axis=0))
    spread = want.std(axis=0)
    assert spread.min() > 0.05  # the episode does exercise both commands (0.47 m/s, 0.08 rad)
    assert np.all(rms < 0.6 * spread), (rms, spread)


def test_the_observation_scaling_has_a_floor():
    """A dimension that never varied in the data (one lidar beam at max range) is scaled by the floor,
    so a wall on that beam is at most 1 / OBS_STD_FLOOR stds away, not thousands."""
    from training.common import OBS_STD_FLOOR, FlooredVecNormalize, std_floor

    vec = make_vec_env("paper", 1, normalize=False)
    vn = FlooredVecNormalize(vec, norm_obs=True, norm_reward=False, clip_obs=1e9)
    space = vec.observation_space
    lidar = fleet_env.parallel_env("paper").observation_layout["lidar"].start
    vn.obs_rms.mean = (space.low + space.high).astype(np.float64) / 2
    vn.obs_rms.var = np.zeros(space.shape)
    vn.obs_rms.mean[lidar] = space.high[lidar]  # the beam always read max range
    wall = vn.obs_rms.mean.copy()
    wall[lidar] = 0.0
    z = vn.normalize_obs(wall[None].astype(np.float32))[0]
    assert z[lidar] == pytest.approx(-1.0 / OBS_STD_FLOOR)
    np.testing.assert_allclose(std_floor(space), OBS_STD_FLOOR * (space.high - space.low), rtol=1e-6)
    vn.obs_rms.var = np.full(space.shape, 1e6)  # a wide spread: the data's std is used, not the floor
    assert vn.normalize_obs(wall[None].astype(np.float32))[0][lidar] == pytest.approx(-space.high[lidar] / 1e3)


def test_a_short_training_run_tracks_better_than_an_untrained_policy(bc_run, tmp_path):
    out, _ = bc_run
    trained = _tracking(LearnedPolicy(None, out))
    vec = make_vec_env("paper", 1)
    save_run(PPO("MlpPolicy", vec, seed=0, policy_kwargs=POLICY_KWARGS, device="cpu"), vec, tmp_path, {})
    untrained = _tracking(LearnedPolicy(None, tmp_path))
    assert trained < 0.5 * untrained


def test_save_load_round_trip_reproduces_actions(tmp_path):
    vec = make_vec_env("paper", 1)
    model = PPO("MlpPolicy", vec, seed=1, n_steps=64, batch_size=64, n_epochs=1, policy_kwargs=POLICY_KWARGS, device="cpu")
    model.learn(128)
    save_run(model, vec, tmp_path, {"test": True})
    env = fleet_env.parallel_env("paper")
    obs, _ = env.reset(seed=0)
    loaded = LearnedPolicy(env, tmp_path).act(obs)
    raw = np.stack([obs[a] for a in obs]).astype(np.float32)
    expected, _ = model.predict(vec.normalize_obs(raw), deterministic=True)
    for i, a in enumerate(obs):
        np.testing.assert_array_equal(loaded[a], np.clip(expected[i], -1, 1).astype(np.float32))


def test_ppo_fine_tunes_from_bc(bc_run, tmp_path):
    import torch

    from training.ppo import train_ppo

    out, _ = bc_run
    config = train_ppo("paper", timesteps=1024, out=tmp_path, copies=1, init_from=out, eval_every=10**9, progress=False,
                       n_steps=128, batch_size=128, n_epochs=1, critic_warmup=512, max_steps=200)
    assert config["transitions_per_second"] > 0 and config["critic_warmup"] == 512
    assert {p.name for p in tmp_path.iterdir()} >= {"model.json", "policy.safetensors", "config.json", "runs"}
    # the BC run's observation scaling is kept as it was, and the exploration std starts low
    bc, tuned = LearnedPolicy(None, out), LearnedPolicy(None, tmp_path)
    np.testing.assert_array_equal(bc.normalizer.mean, tuned.normalizer.mean)
    np.testing.assert_array_equal(bc.normalizer.var, tuned.normalizer.var)
    assert float(tuned.policy.log_std.detach().exp().max()) < 0.2
    # after the 512 warm-up transitions the actor trains again
    from training.ppo import _actor_params

    assert not all(torch.equal(p, q) for p, q in zip(_actor_params(bc.policy)[:-1], _actor_params(tuned.policy)[:-1]))


def test_a_critic_warmup_leaves_the_actor_unchanged(bc_run, tmp_path):
    import torch

    from training.ppo import _actor_params, train_ppo

    out, _ = bc_run
    train_ppo("paper", timesteps=512, out=tmp_path, copies=1, init_from=out, eval_every=10**9, progress=False,
              n_steps=128, batch_size=128, n_epochs=2, critic_warmup=512, init_std=0.1, max_steps=200)
    before, after = LearnedPolicy(None, out).policy, LearnedPolicy(None, tmp_path).policy
    for p, q in zip(_actor_params(before)[:-1], _actor_params(after)[:-1]):
        torch.testing.assert_close(p, q)
    assert not torch.equal(before.value_net.weight, after.value_net.weight)  # the critic did learn


def test_follower_v1_trains_with_plain_sb3_ppo():
    env = gymnasium.make("fleet_env/Follower-v4", max_steps=50)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(128)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.shape == action.shape


def test_trained_policies_in_the_benchmark(bc_run):
    from fleet_env import benchmark as bm

    out, _ = bc_run
    result = bm.benchmark([f"bc:{out}"], "tiny", episodes=1, workers=1, progress=False)
    assert {r["policy"] for r in result["table"]} == {f"bc:{out}"}
    with pytest.raises(ValueError, match="no trained model"):
        make_policy("ppo:/nonexistent", fleet_env.parallel_env("paper"))


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train", "bc", "--scenario", "papr"], "fleet-env train bc: mixture part 'papr': unknown scenario 'papr'"),
        (["train", "ppo", "--scenario", "paper", "--init-from", "/nonexistent"], "fleet-env train ppo: no trained model at /nonexistent"),
        (["benchmark", "--policy", "bc:/nonexistent", "--suite", "tiny"], "policy 'bc:/nonexistent': no trained model at /nonexistent"),
        (["benchmark", "--policy", "pid", "--suite", "tiny"], "unknown policy 'pid'"),
        (["benchmark", "--policy", "expert", "--suite", "huge"], "unknown suite 'huge'"),
        (["demo", "--scenario", "papr", "--no-gif"], "fleet-env demo: unknown scenario 'papr'"),
        (["train", "bc", "--scenario", "paper", "--dataset", "fleet/none-v0"], "fleet-env train bc:"),
        (["record", "--dataset-id", "fleet/x-v0", "--scenario", "papr", "--episodes", "1"], "fleet-env record:"),
        (["record", "--dataset-id", "fleet/paper-expert", "--episodes", "1"], "fleet-env record: a dataset id is namespace/name-vN"),
    ],
)
def test_training_user_errors_are_one_line(argv, message, capsys, tmp_path):
    from fleet_env.cli import main

    assert main(argv + ([] if argv[0] == "record" else ["--out", str(tmp_path)])) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("algo", ["bc", "ppo", "rllib"])
def test_train_commands_write_under_out_unless_told(algo, capsys):
    """Every train command's default folder is under out/train/: a run without --out never overwrites the
    committed models in models/."""
    from fleet_env.cli import main

    with pytest.raises(SystemExit):
        main(["train", algo, "--help"])
    assert f"(default: out/train/{algo})" in capsys.readouterr().out


def test_a_learned_policy_names_an_observation_size_it_was_not_trained_for(bc_run):
    """A model fed observations of another size (an env made with another observation config) is refused
    in words, at construction where the env is known, else at the first act()."""
    out, _ = bc_run
    wide = {"observation": {"lidar": {"n_beams": 32}}}
    with pytest.raises(ValueError, match="takes observations of 58 values, the env gives 74"):
        make_policy(f"bc:{out}", fleet_env.parallel_env("paper", **wide))
    with pytest.raises(ValueError, match="takes observations of 58 values, the env gives 74"):
        LearnedPolicy(fleet_env.vector_env(2, "paper", **wide), out)
    env = fleet_env.parallel_env("paper", **wide)
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="the env gives 74"):
        LearnedPolicy(None, out).act(obs)
    assert set(LearnedPolicy(fleet_env.parallel_env("paper"), out).act(fleet_env.parallel_env("paper").reset(seed=0)[0])) == {"follower_0", "follower_1"}


def test_a_learned_policy_drives_alike_under_either_action_mode(bc_run):
    """A model acts in the action mode it was trained in (model.json's env.action_mode); on an env with the
    other mode its actions are converted through the env's mapping, so the applied commands are the same."""
    out, _ = bc_run
    assert LearnedPolicy(None, out).meta["env"]["action_mode"] == "rate"
    runs = {}
    for mode in ("rate", "absolute"):
        env = fleet_env.parallel_env("paper", max_steps=120, action={"mode": mode})
        policy = make_policy(f"bc:{out}", env)
        obs, infos = env.reset(seed=0)
        commands = []
        while env.agents:
            obs, _, _, _, infos = env.step(policy.act(obs, infos))
            commands.append([infos[a]["command"] for a in env.possible_agents])
        runs[mode] = np.asarray(commands)
    assert runs["rate"].shape == runs["absolute"].shape == (120, 2, 2) and np.abs(runs["rate"]).max() > 0.1
    np.testing.assert_allclose(runs["absolute"], runs["rate"], atol=1e-4)  # (float32 actions)


def test_the_best_evaluated_checkpoint_is_selected(tmp_path):
    from training.ppo import select_best

    run = tmp_path / "runs" / "1"
    for step in (100, 200, 300):
        (run / "checkpoints" / str(step)).mkdir(parents=True)
        for name in ("model.json", "policy.safetensors", "state.json"):
            (run / "checkpoints" / str(step) / name).write_text(f"{name} {step}")
    np.savez(run / "evaluations.npz", timesteps=np.array([100, 200, 300]),
             results=np.array([[1.0, 2.0], [5.0, 4.0], [3.0, 3.0]]), ep_lengths=np.ones((3, 2)))
    assert select_best(tmp_path, run) == 200
    assert (tmp_path / "model.json").read_text() == "model.json 200" and (tmp_path / "policy.safetensors").read_text() == "policy.safetensors 200"
    (run / "checkpoints" / "200" / "state.json").unlink()  # an incomplete checkpoint: the next best complete one
    assert select_best(tmp_path, run) == 300


def test_the_bc_term_trains_the_actor_on_the_demonstrations(bc_run, tmp_path):
    """With PPO's own learning rate at 0 only the BC term can move the actor: it does, and the BC run's
    demonstrations are required for it."""
    import torch

    from training.ppo import _actor_params, train_ppo

    out, _ = bc_run
    train_ppo("paper", timesteps=768, out=tmp_path, copies=1, init_from=out, eval_every=10**9, progress=False,
              n_steps=256, batch_size=128, n_epochs=1, learning_rate=0.0, bc_steps=3, max_steps=200)
    before, after = LearnedPolicy(None, out).policy, LearnedPolicy(None, tmp_path).policy
    assert not torch.equal(_actor_params(before)[0], _actor_params(after)[0])
    with pytest.raises(ValueError, match="a BC term needs the BC run's demonstrations"):
        train_ppo("paper", timesteps=256, out=tmp_path / "x", copies=1, init_from=tmp_path, eval_every=10**9,
                  progress=False, n_steps=256, batch_size=128, bc_steps=3, max_steps=200)


def test_a_real_run_keeps_its_best_checkpoint_and_a_second_run_keeps_the_first_ones_files(tmp_path):
    import json

    from training.ppo import train_ppo

    kw = dict(out=tmp_path, copies=1, progress=False, n_steps=64, batch_size=128, n_epochs=1, max_steps=40)
    config = train_ppo("paper", 512, eval_every=128, **kw)
    step, run = config["selected_checkpoint"], tmp_path / "runs" / "1"
    ev = np.load(run / "evaluations.npz")
    assert step == int(ev["timesteps"][np.argmax(ev["results"].mean(axis=1))]) and len(ev["timesteps"]) == 4
    # each evaluation episode's mean tracking error, contact and copy, beside its return (the learning curve's)
    assert ev["tracking_error"].shape == ev["collided"].shape == ev["copy"].shape == ev["results"].shape
    assert np.all((ev["tracking_error"] > 0) & (ev["tracking_error"] < 50)) and ev["collided"].dtype == bool
    ckpt = run / "checkpoints" / str(step)
    assert (tmp_path / "policy.safetensors").read_bytes() == (ckpt / "policy.safetensors").read_bytes()
    first = {p: p.read_bytes() for p in run.rglob("*") if p.is_file() and p.suffix != ".csv"}
    # a second run in the same folder, without an evaluation, keeps its own last weights in runs/2 ...
    config = train_ppo("paper", 128, eval_every=10**6, **kw)
    assert config["selected_checkpoint"] is None and config["run"] == "runs/2"
    assert (tmp_path / "policy.safetensors").read_bytes() == (tmp_path / "runs" / "2" / "final" / "policy.safetensors").read_bytes()
    assert json.loads((tmp_path / "config.json").read_text())["timesteps"] == 128
    # ... and leaves every file of the first run as it was
    assert all(p.read_bytes() == raw for p, raw in first.items())


@pytest.mark.parametrize("conditions", [{}, {"localisation_position_std": 0.1}])
def test_batched_recording_equals_one_env_per_episode(conditions):
    """Demonstrations recorded in a vector env are the samples one env per episode gives, in that order,
    labelled by the expert without its noise filter (training.bc.NOISE_FILTER)."""
    from baselines.expert import ExpertPolicy
    from training.bc import NOISE_FILTER, _episodes

    kwargs = {"scenario": "random", "scenario_options": {"n_followers": 2}, "max_steps": 40, "conditions": conditions}
    seeds = [11, 12, 13]
    got = _episodes((0, kwargs, seeds, None, 0, NOISE_FILTER))
    obs, actions = [], []
    for s in seeds:
        env = fleet_env.parallel_env(**kwargs)
        expert = ExpertPolicy(env, "oracle", noise_filter=False)
        o, i = env.reset(seed=s)
        while env.agents:
            label = expert.act(o, i)
            obs += [o[a] for a in env.agents]
            actions += [label[a] for a in env.agents]
            o, _, _, _, i = env.step(label)
    np.testing.assert_array_equal(got["obs"], np.asarray(obs))
    np.testing.assert_array_equal(got["actions"], np.asarray(actions))
    assert got["episode"].tolist() == sorted(got["episode"].tolist()) and set(got["episode"]) == set(seeds)


@pytest.mark.parametrize("net", [(), (0, 8), (8.5,), [True], "256"])
def test_train_bc_rejects_a_bad_net_naming_it(tmp_path, net):
    with pytest.raises(UsageError, match="net must be"):
        train_bc("paper", 1, tmp_path / "out", net=net)
    assert not (tmp_path / "out").exists()


def test_train_bc_rejects_a_bad_noise_filter_naming_it(tmp_path):
    with pytest.raises(UsageError, match="noise_filter must be True or False, got 0"):
        train_bc("paper", 1, tmp_path / "out", noise_filter=0)
    assert not (tmp_path / "out").exists()
