"""Model files are data, and training never deletes or half-writes: pickled models do not run, tampered
ones are refused, a folder that is not a run is not written without --overwrite, an interrupted run
leaves the previous model intact and PPO resumes from its last checkpoint."""

import base64
import json
import os
import pickle
import signal
import zipfile

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
from stable_baselines3 import PPO  # noqa: E402

import fleet_env  # noqa: E402
from baselines import make_policy  # noqa: E402
from fleet_env._files import signals_deferred, write_atomic  # noqa: E402
from fleet_env.cli import main  # noqa: E402
from training.common import POLICY_KWARGS, LearnedPolicy, make_vec_env, save_run  # noqa: E402
from training.model_files import ModelFileError, convert_legacy  # noqa: E402
from training.run_folder import Interrupted  # noqa: E402


class _Evil:
    """Unpickled, it would create the marker file."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


def _malicious_model(folder, marker):
    folder.mkdir()
    blob = pickle.dumps(_Evil(marker))
    (folder / "vecnormalize.pkl").write_bytes(blob)
    with zipfile.ZipFile(folder / "model.zip", "w") as z:
        z.writestr("data", json.dumps({"policy_class": {":type:": "x", ":serialized:": base64.b64encode(blob).decode()},
                                       "policy_kwargs": {"net_arch": [8]}}))
        z.writestr("policy.pth", blob)
    (folder / "config.json").write_text(json.dumps({"algo": "bc", "env_kwargs": {}}))
    return folder


def _saved(folder, seed=0):
    vec = make_vec_env("paper", 1)
    model = PPO("MlpPolicy", vec, seed=seed, policy_kwargs=POLICY_KWARGS, device="cpu")
    save_run(model, vec, folder, {"algo": "bc"})
    return model, vec


def _files(folder):
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("how", ["make_policy", "benchmark", "init-from", "convert-model"])
def test_a_malicious_pickle_where_a_model_is_expected_does_not_run(tmp_path, how, capsys):
    marker = tmp_path / "ran"
    bad = _malicious_model(tmp_path / "model", marker)
    if how == "make_policy":
        with pytest.raises(ValueError, match="pickled model .* can run code.*fleet-env convert-model"):
            make_policy(f"bc:{bad}", fleet_env.parallel_env("paper"))
    else:
        argv = {"benchmark": ["benchmark", "--policy", f"bc:{bad}", "--suite", "tiny", "--out", str(tmp_path / "b")],
                "init-from": ["train", "ppo", "--scenario", "paper", "--init-from", str(bad), "--out", str(tmp_path / "p")],
                "convert-model": ["convert-model", str(bad), "--out", str(tmp_path / "c")]}[how]
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
        assert "pickle" in err or "policy.pth" in err or "refers to" in err
    assert not marker.exists()


def test_a_trusted_old_model_converts_to_the_same_actions(tmp_path):
    vec = make_vec_env("paper", 1)
    model = PPO("MlpPolicy", vec, seed=3, n_steps=64, batch_size=64, n_epochs=1, policy_kwargs=POLICY_KWARGS, device="cpu")
    model.learn(128)
    old = tmp_path / "old"
    old.mkdir()
    model.save(old / "model.zip")  # the format of earlier releases: SB3's zip and the pickled VecNormalize
    vec.save(str(old / "vecnormalize.pkl"))
    (old / "config.json").write_text(json.dumps({"algo": "ppo", "env_kwargs": {}}))
    with pytest.raises(ValueError, match="convert-model"):
        LearnedPolicy(None, old)
    convert_legacy(old, tmp_path / "new")
    obs = np.stack(list(fleet_env.parallel_env("paper").reset(seed=1)[0].values())).astype(np.float32)
    expected, _ = model.predict(vec.normalize_obs(obs), deterministic=True)
    np.testing.assert_array_equal(LearnedPolicy(None, tmp_path / "new").act(obs[None])[0], np.clip(expected, -1, 1).astype(np.float32))
    assert not list((tmp_path / "new").glob("*.pkl")) and not list((tmp_path / "new").glob("*.zip"))


def test_model_files_that_do_not_belong_together_are_refused(tmp_path):
    _saved(tmp_path / "a", seed=0)
    _saved(tmp_path / "b", seed=1)
    (tmp_path / "a" / "policy.safetensors").write_bytes((tmp_path / "b" / "policy.safetensors").read_bytes())
    with pytest.raises(ModelFileError, match="SHA-256 differs"):
        LearnedPolicy(None, tmp_path / "a")
    (tmp_path / "b" / "model.json").write_text("{not json")
    with pytest.raises(ModelFileError, match="not a model description"):
        LearnedPolicy(None, tmp_path / "b")


def test_the_committed_models_are_data():
    for name in ("bc", "ppo"):
        folder = fleet_env.__path__[0] + f"/../models/{name}"
        assert not [p for p in os.listdir(folder) if p.endswith((".pkl", ".zip"))]
        policy = LearnedPolicy(fleet_env.parallel_env("paper"), folder)
        assert policy.meta["algo"] == name.split("_")[0] and policy.meta["env"]["observation_size"] == 58


def test_a_folder_that_is_not_a_run_is_not_written_without_overwrite(tmp_path, capsys):
    from training.ppo import train_ppo

    for sub in ("eval", "checkpoints", "final"):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / "mine.txt").write_text(f"the user's {sub}")
    before = _files(tmp_path)
    assert main(["train", "bc", "--scenario", "paper", "--out", str(tmp_path)]) == 2
    assert "not empty and holds no earlier `fleet-env train bc` run" in capsys.readouterr().err
    train_ppo("paper", 64, out=tmp_path, copies=1, progress=False, n_steps=64, batch_size=64, n_epochs=1, max_steps=30,
              eval_every=10**6, overwrite=True)
    after = _files(tmp_path)
    assert all(after[p] == raw for p, raw in before.items())  # nothing of the user's was touched
    assert {"model.json", "policy.safetensors", "config.json"} <= {p.name for p in tmp_path.iterdir()}


def test_an_interrupted_bc_run_leaves_the_previous_model_intact(tmp_path, monkeypatch):
    import training.bc as bc

    _saved(tmp_path)
    (tmp_path / "config.json").write_text(json.dumps({"algo": "bc", "samples": 1}))
    before = _files(tmp_path)
    record = bc.record

    def term_in_a_dagger_round(parts, episodes, seed=0, driver=None, rnd=0, *args, **kwargs):
        if rnd >= 1:
            os.kill(os.getpid(), signal.SIGTERM)  # as `kill PID` during the round
        return record(parts, episodes, seed, driver, rnd, *args, **kwargs)

    monkeypatch.setattr(bc, "record", term_in_a_dagger_round)
    with pytest.raises(Interrupted, match="nothing was written into"):
        bc.train_bc("paper", episodes=1, epochs=1, dagger=2, dagger_episodes=1, out=tmp_path, max_steps=30, progress=False)
    assert _files(tmp_path) == before
    LearnedPolicy(None, tmp_path)  # still loads
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


def test_the_command_line_ends_an_interrupted_run_with_one_line_saying_what_was_kept(tmp_path, monkeypatch, capsys):
    import training.bc as bc

    def term(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)
        raise AssertionError("not reached: SIGTERM stops the run")

    monkeypatch.setattr(bc, "record", term)
    assert main(["train", "bc", "--scenario", "paper", "--episodes", "1", "--out", str(tmp_path / "bc")]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == f"fleet-env train bc: interrupted before the end: nothing was written into {tmp_path / 'bc'}"
    assert not any((tmp_path / "bc").iterdir())  # (the folder the --out check made, empty)


def test_an_interrupted_ppo_run_keeps_a_checkpoint_and_resumes_from_it(tmp_path, monkeypatch):
    import training.ppo as ppo

    kw = dict(out=tmp_path, copies=1, progress=False, n_steps=64, batch_size=64, n_epochs=1, max_steps=30, eval_every=128)
    ppo.train_ppo("paper", 128, **kw)
    model_before = {n: (tmp_path / n).read_bytes() for n in ("model.json", "policy.safetensors", "config.json")}
    evaluate, calls = ppo.evaluate_policy, []

    def term_on_the_second_evaluation(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:  # (the run ends right after this evaluation's checkpoint)
            os.kill(os.getpid(), signal.SIGTERM)
        return evaluate(*args, **kwargs)

    monkeypatch.setattr(ppo, "evaluate_policy", term_on_the_second_evaluation)
    with pytest.raises(Interrupted, match=r"SIGTERM: stopped at 256 transitions; kept the checkpoint .*runs/2/checkpoints/256 .*--resume.* unchanged"):
        ppo.train_ppo("paper", 640, **kw)
    assert {n: (tmp_path / n).read_bytes() for n in model_before} == model_before
    run = tmp_path / "runs" / "2"
    assert json.loads((run / "config.json").read_text())["status"] == "interrupted"
    monkeypatch.setattr(ppo, "evaluate_policy", evaluate)
    config = ppo.train_ppo(None, None, out=tmp_path, progress=False, resume=True)
    assert config["resumed_from"] == 256 and config["run"] == "runs/2" and config["timesteps"] == 640
    ev = np.load(run / "evaluations.npz")
    assert ev["timesteps"].tolist() == [128, 256, 384, 512, 640]  # the interrupted run's evaluations kept, then on
    assert sorted(int(p.name) for p in (run / "checkpoints").iterdir()) == [128, 256, 384, 512, 640]
    assert (tmp_path / "policy.safetensors").read_bytes() != model_before["policy.safetensors"]


@pytest.mark.parametrize("argv", [["demo", "--no-gif"], ["benchmark", "--policy", "expert", "--suite", "tiny"], ["reproduce"]])
def test_an_unwritable_out_is_refused_before_any_work(argv, tmp_path, capsys):
    taken = tmp_path / "a-file"
    taken.write_text("mine")
    assert main(argv + ["--out", str(taken)]) == 2
    out, err = capsys.readouterr()
    assert f"--out {taken} is an existing file" in err and "wrote" not in out and taken.read_text() == "mine"
    assert main(argv + ["--out", str(taken / "sub")]) == 2  # a folder that cannot be made (a file is in the way)
    assert f"--out {taken / 'sub'} cannot be written" in capsys.readouterr().err


def test_an_interrupted_write_leaves_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "model.json"
    path.write_text("old")

    def fail(*args):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        write_atomic(path, "new")
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["model.json"]


def test_signals_are_held_while_files_are_renamed_and_delivered_after():
    got = []
    old = signal.signal(signal.SIGTERM, lambda *a: got.append("term"))
    try:
        with signals_deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            assert got == []
        assert got == ["term"]
    finally:
        signal.signal(signal.SIGTERM, old)


def _pickled_as(monkeypatch, state: dict) -> bytes:
    """A pickle of a 'training.common.FlooredVecNormalize' whose saved attributes are ``state``."""
    import training.common

    class Fake:
        def __getstate__(self):
            return state

    Fake.__module__, Fake.__qualname__, Fake.__name__ = "training.common", "FlooredVecNormalize", "FlooredVecNormalize"
    monkeypatch.setattr(training.common, "FlooredVecNormalize", Fake)
    return pickle.dumps(Fake())


@pytest.mark.parametrize("state, message", [
    ({"__array_interface__": {"data": (16, True), "shape": (8,), "typestr": "<f8"}}, "sets the attribute"),
    ({"obs_rms": None, "norm_reward": False}, "no obs_rms"),
    ({"norm_reward": False, "epsilon": 1e-8, "clip_obs": 10.0, "gamma": 0.99, "clip_reward": 10.0}, "no obs_rms"),
])
def test_crafted_statistics_are_refused_by_the_converter(tmp_path, monkeypatch, state, message):
    vec = make_vec_env("paper", 1)
    model = PPO("MlpPolicy", vec, seed=0, policy_kwargs=POLICY_KWARGS, device="cpu")
    old = tmp_path / "old"
    old.mkdir()
    model.save(old / "model.zip")
    (old / "vecnormalize.pkl").write_bytes(_pickled_as(monkeypatch, state))
    (old / "config.json").write_text(json.dumps({"algo": "ppo"}))
    with pytest.raises(ModelFileError, match=message):
        convert_legacy(old, tmp_path / "new")
    assert not (tmp_path / "new" / "model.json").exists()


@pytest.mark.parametrize("edit, message", [
    (lambda m: m["normalizer"].update(mean=[0.0]), "normalizer.mean must list 58 numbers"),
    (lambda m: m["env"].update(name="another_env"), "not fleet_v4"),
    (lambda m: m["architecture"].update(net_arch={"pi": [6000, 6000], "vf": [64]}), "net_arch must be"),
    (lambda m: m["env"]["observation_layout"].update(lidar=[0, 3]), "observation_layout must cover"),
])
def test_a_model_json_that_does_not_describe_its_model_is_refused_before_anything_is_built(tmp_path, edit, message):
    _saved(tmp_path)
    meta = json.loads((tmp_path / "model.json").read_text())
    edit(meta)
    (tmp_path / "model.json").write_text(json.dumps(meta))
    with pytest.raises(ModelFileError, match=message):
        LearnedPolicy(None, tmp_path)
