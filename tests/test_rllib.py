"""RLlib (the ``rllib`` extra, in its own environment: ``.ci/run`` makes it): one PPO iteration with one
shared policy trains locally and checkpoints, the checkpoint acts as a benchmark policy, and render()
works through RLlib's ParallelPettingZooEnv."""

import os
import warnings

import numpy as np
import pytest

import fleet_env

ray = pytest.importorskip("ray")


def test_one_rllib_iteration_trains_checkpoints_and_acts(tmp_path):
    from fleet_env.cli import main
    from fleet_env.rollout import make_policy

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = tmp_path / "run"
        assert main(["train", "rllib", "--iterations", "1", "--train-batch", "400", "--max-steps", "100", "--out", str(out)]) == 0
        assert (out / "checkpoint").is_dir() and (out / "config.json").exists()
        first = sorted(p.relative_to(out) for p in (out / "checkpoint").rglob("*"))
        # a second run into the same folder swaps its checkpoint in whole, leaving no temporary folder
        assert main(["train", "rllib", "--iterations", "1", "--train-batch", "400", "--max-steps", "100", "--out", str(out)]) == 0
        assert sorted(p.relative_to(out) for p in (out / "checkpoint").rglob("*")) == first
        assert sorted(p.name for p in out.iterdir()) == ["checkpoint", "config.json"]
        env = fleet_env.parallel_env("paper", max_steps=10)
        policy = make_policy(f"rllib:{out}", env)
        obs, infos = env.reset(seed=0)
        while env.agents:
            actions = policy.act(obs, infos)
            assert all(a.shape == (2,) and np.all(np.abs(a) <= 1) for a in actions.values())
            obs, _, _, _, infos = env.step(actions)
    ray.shutdown()


def test_render_works_through_rllibs_wrapper():
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    pytest.importorskip("pygame")
    wrapped = ParallelPettingZooEnv(fleet_env.parallel_env("paper", render_mode="rgb_array"))
    wrapped.reset(seed=0)
    frame = wrapped.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8


def test_a_bad_scenario_is_one_line(capsys):
    from fleet_env.cli import main

    assert main(["train", "rllib", "--scenario", "papr", "--iterations", "1"]) == 2
    assert "unknown scenario 'papr'" in capsys.readouterr().err


def test_two_ray_nodes_on_this_machine_train_with_the_env_runners_on_the_second(tmp_path):
    """A Ray head and a second node on this machine (`ray start --head`, `ray start --address=...` with a
    resource of its own), two iterations with the env runner placed on the second node by that resource, the
    checkpoint acting as rllib:, both nodes stopped. Each node runs as `ray start --block` in a session of
    its own and is stopped by ending that session (no `ray stop`, which would stop every Ray on the machine)."""
    import json
    import secrets
    import shutil
    import signal
    import socket
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    from fleet_env.rollout import make_policy

    ray_cli = str(Path(sys.executable).parent / "ray")
    token = tmp_path / "token"  # Ray's token authentication, with a token of this test's own
    token.write_text(secrets.token_hex(32))
    env = dict(os.environ, RAY_AUTH_TOKEN_PATH=str(token))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    temp = tempfile.mkdtemp(prefix="ray-", dir="/tmp")  # short: Ray's socket paths live under it
    nodes = []

    def start_node(*args):
        node = subprocess.Popen([ray_cli, "start", "--block", "--node-ip-address=127.0.0.1", "--disable-usage-stats", *args], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
        nodes.append(node)
        seen = []
        for line in node.stdout:  # up once it says it blocks
            seen.append(line)
            if "block forever" in line:
                return
        raise AssertionError("ray start ended: " + "".join(seen[-20:]))

    try:
        start_node("--head", f"--port={port}", "--num-cpus=1", '--resources={"head_node": 1}', "--include-dashboard=false", f"--temp-dir={temp}")
        start_node(f"--address=127.0.0.1:{port}", "--num-cpus=2", '--resources={"sampler": 2}')
        out = tmp_path / "run"
        train = subprocess.run([sys.executable, "-m", "fleet_env.cli", "train", "rllib", "--address", f"127.0.0.1:{port}", "--env-runners", "1",
                                "--runner-resource", "sampler=1", "--iterations", "2", "--train-batch", "200", "--max-steps", "50", "--out", str(out)],
                               env=env, capture_output=True, text=True, timeout=600)
        assert train.returncode == 0, train.stderr[-3000:]
        config = json.loads((out / "config.json").read_text())
        samplers = [n["id"] for n in config["nodes"] if "sampler" in n["resources"]]
        assert len(config["nodes"]) == 2 and len(samplers) == 1
        assert config["env_runner_nodes"] == samplers and config["driver_node"] != samplers[0]  # sampled on the second node
        assert len(config["episode_return_mean"]) == 2
        env1 = fleet_env.parallel_env("paper", max_steps=5)
        policy = make_policy(f"rllib:{out}", env1)
        obs, infos = env1.reset(seed=0)
        while env1.agents:
            obs, _, _, _, infos = env1.step(policy.act(obs, infos))
    finally:
        for node in nodes[::-1]:  # each node's session: `ray start` and the daemons it started
            os.killpg(node.pid, signal.SIGKILL)
            node.wait(60)
        shutil.rmtree(temp, ignore_errors=True)  # (the folder this test made)
        current = Path("/tmp/ray/ray_current_cluster")  # `ray start --head` names its cluster there: ours is gone
        if current.exists() and current.read_text().strip().endswith(f":{port}"):
            current.unlink()
    assert all(node.returncode == -signal.SIGKILL for node in nodes)
