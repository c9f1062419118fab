"""Gymnasium registration (Follower-v4), metrics, the demo CLI and rendering."""

import json
import os

import gymnasium
import numpy as np
import pytest

import fleet_env
from fleet_env.cli import main
from fleet_env.metrics import EpisodeRecorder, format_table


def test_follower_v1_is_registered_on_import():
    assert "fleet_env/Follower-v4" in gymnasium.registry
    env = gymnasium.make("fleet_env/Follower-v4")
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert "tracking_error" in info
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert isinstance(reward, float) and not terminated
    env.close()


def test_gymnasium_env_checker():
    from gymnasium.utils.env_checker import check_env

    check_env(gymnasium.make("fleet_env/Follower-v4").unwrapped, skip_render_check=True)


def test_sb3_env_checker():
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3.check_env(gymnasium.make("fleet_env/Follower-v4").unwrapped, warn=True)


def test_follower_v1_is_seeded_and_truncates():
    def roll(seed):
        env = gymnasium.make("fleet_env/Follower-v4", scenario="random", scenario_options={"n_followers": 3}, max_steps=40)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        rng = np.random.default_rng(0)
        for _ in range(40):
            obs, r, term, trunc, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
            out.append(obs)
            if term or trunc:
                break
        return np.array(out), trunc

    a, trunc = roll(3)
    b, _ = roll(3)
    np.testing.assert_array_equal(a, b)
    assert trunc and len(a) == 41


def test_metrics_summary_and_table():
    env = fleet_env.parallel_env("paper", max_steps=50)
    obs, infos = env.reset(seed=0)
    rec = EpisodeRecorder(env)
    rec.reset(infos)
    while env.agents:
        obs, rewards, *_, infos = env.step({a: np.array([-1.0, 0.0]) for a in env.agents})  # stand still
        rec.record(infos, rewards)
    s = rec.summary()
    f0 = s["followers"]["follower_0"]
    assert f0["collisions"] == 0 and 0 <= f0["saturation"] <= 1
    # the followers stand still while their targets drive off at the leader's ~1 m/s
    assert 1.5 < f0["mean_tracking_error"] < f0["max_tracking_error"] < 1.0 + 5.0 + 0.1
    assert f0["smoothness"] == 0.0 and f0["saturation"] == 0.0
    assert s["fleet"]["steps"] == 50
    assert "follower_1" in format_table(s)


def test_demo_cli_writes_metrics_and_gif(tmp_path, capsys):
    pytest.importorskip("pygame")
    pytest.importorskip("PIL")
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    rc = main(["demo", "--scenario", "random", "--followers", "2", "--seed", "1", "--max-steps", "60", "--out", str(tmp_path)])
    assert rc == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert set(metrics["followers"]) == {"follower_0", "follower_1"}
    assert metrics["fleet"]["steps"] == 60
    gif = (tmp_path / "episode.gif").read_bytes()
    assert gif[:6] in (b"GIF87a", b"GIF89a")
    out = capsys.readouterr().out
    assert "mean err" in out and "fleet" in out


def test_demo_cli_rejects_bad_arguments(capsys):
    assert main(["demo", "--followers", "3", "--no-gif"]) == 2  # paper has 2 followers
    assert "exactly 2 followers" in capsys.readouterr().err
    for option, value in (("--gif-every", "0"), ("--gif-speed", "0"), ("--gif-every", "x")):
        with pytest.raises(SystemExit) as exc:  # (argparse's own usage error)
            main(["demo", option, value])
        assert exc.value.code == 2 and f"argument {option}" in capsys.readouterr().err


def test_rgb_frames_show_the_fleet():
    pytest.importorskip("pygame")
    env = fleet_env.parallel_env("paper", render_mode="rgb_array", render={"lidar": True})
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (480, 640, 3)
    # the leader and each follower are drawn in their figure colours
    from fleet_env.render import VEHICLES

    assert all(np.all(frame == VEHICLES[i], axis=-1).sum() > 100 for i in range(3))
    env.close()


def test_render_none_returns_none_and_pygame_is_lazy():
    import sys

    env = fleet_env.parallel_env("paper")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="without a render_mode"):  # (as Gymnasium's envs warn)
        assert env.render() is None
    assert "fleet_env.render" not in sys.modules or "pygame" in sys.modules


def test_follower_env_gives_the_experts_action_and_says_when_it_ended():
    import gymnasium as gym

    from fleet_env.control.expert import ExpertPolicy

    env = gym.make("fleet_env/Follower-v4", max_steps=5)
    obs, info = env.reset(seed=0)
    twin = fleet_env.parallel_env("paper", max_steps=5)
    expert = ExpertPolicy(twin)
    o, i = twin.reset(seed=0)
    for _ in range(5):
        want = expert.act(o, i)
        np.testing.assert_array_equal(info["expert_action"], want["follower_0"])
        obs, _, term, trunc, info = env.step(info["expert_action"])
        o, _, _, _, i = twin.step(want)
        np.testing.assert_array_equal(obs, o["follower_0"])
    assert trunc
    with pytest.raises(RuntimeError, match="ended"):
        env.unwrapped.step(np.zeros(2, dtype=np.float32))


def test_render_before_reset_is_a_clear_error():
    env = fleet_env.parallel_env("paper", render_mode="rgb_array")
    with pytest.raises(RuntimeError, match="before reset"):
        env.render()


def test_demo_reports_the_gifs_frames_and_writes_strict_json(tmp_path, capsys):
    pytest.importorskip("PIL")
    from PIL import Image

    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    assert main(["demo", "--max-steps", "40", "--gif-every", "1", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    with Image.open(tmp_path / "episode.gif") as gif:
        assert f"({gif.n_frames} frames)" in out
    def no_nan(name):
        raise AssertionError(f"{name} in metrics.json")
    summary = json.loads((tmp_path / "metrics.json").read_text(), parse_constant=no_nan)
    assert summary["fleet"]["max_tracking_error_after_start"] is None  # 4 s: nothing after the first 10 s
    assert "max err after 10 s" in out


@pytest.mark.parametrize("argv, option", [
    (["reproduce", "--max-steps", "0"], "--max-steps"), (["demo", "--seed", "-1"], "--seed"), (["benchmark", "--episodes", "-1"], "--episodes"),
    (["benchmark", "--workers", "0"], "--workers"), (["record", "--dataset-id", "fleet/x-v0", "--episodes", "0"], "--episodes"),
    (["demo", "--max-steps", "nan"], "--max-steps"), (["paper-numbers", "--seconds", "inf"], "--seconds"),
])
def test_option_errors_name_the_option_before_any_work(argv, option, capsys):
    with pytest.raises(SystemExit) as exc:  # argparse's usage error, naming the option
        main(argv)
    assert exc.value.code == 2 and f"argument {option}" in capsys.readouterr().err


def test_the_spec_is_one_help_away_after_import_fleet_env():
    import subprocess
    import sys

    code = "import fleet_env; d = fleet_env.parallel.FleetParallelEnv.__doc__; print('## Observation space' in d and '| 6 .. 13 | target_path' in d)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "True"


def test_benchmark_without_a_policy_benchmarks_the_expert(tmp_path):
    assert main(["benchmark", "--suite", "tiny", "--episodes", "1", "--workers", "1", "--out", str(tmp_path)]) == 0
    assert {r["policy"] for r in json.loads((tmp_path / "results.json").read_text())["table"]} == {"expert"}


def test_a_demo_of_another_scenario_has_its_own_folder_and_a_seed_that_shows_a_reconfiguration(tmp_path, monkeypatch):
    from baselines.expert import ExpertPolicy
    from fleet_env.cli import DEMO_SEEDS

    monkeypatch.chdir(tmp_path)
    assert main(["demo", "--scenario", "random", "--no-gif", "--max-steps", "20"]) == 0
    assert json.loads((tmp_path / "out" / "demo-random" / "metrics.json").read_text())["seed"] == DEMO_SEEDS["random"]
    assert not (tmp_path / "out" / "demo").exists()  # the paper's demo is not replaced
    env = fleet_env.parallel_env("random")
    expert = ExpertPolicy(env)
    obs, infos = env.reset(seed=DEMO_SEEDS["random"])
    assert infos["follower_0"]["n_obstacles"] > 0
    while env.agents and not infos["follower_0"]["reconfiguring"]:
        obs, _, _, _, infos = env.step(expert.act(obs, infos))
    assert env.agents, "the demo's random layout never changes its formation"
