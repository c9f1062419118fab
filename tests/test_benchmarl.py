"""BenchMARL (its own venv: make test-benchmarl): fleet_env's task class runs a short MAPPO experiment and its
evaluation with no glue."""

import json

import pytest

pytest.importorskip("benchmarl")


def _experiment(tmp_path, task):
    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    config = ExperimentConfig.get_from_yaml()
    config.sampling_device = config.train_device = config.buffer_device = "cpu"
    config.max_n_frames = 2 * 4 * 40  # two iterations
    config.on_policy_collected_frames_per_batch = 4 * 40
    config.on_policy_n_envs_per_worker = 4  # one batched FleetTorchRLEnv of 4 copies
    config.on_policy_n_minibatch_iters = 1
    config.on_policy_minibatch_size = 80
    config.evaluation = True
    config.evaluation_interval = 4 * 40
    config.evaluation_episodes = 2
    config.loggers = ["csv"]
    config.create_json = True
    config.save_folder = str(tmp_path)
    config.checkpoint_interval = 0
    config.checkpoint_at_end = False
    config.render = False
    model = MlpConfig.get_from_yaml()
    return Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=model, critic_model_config=model,
                      seed=0, config=config)


def test_a_short_mappo_experiment_and_its_evaluation_run_on_the_fleet_task(tmp_path):
    from fleet_env.benchmarl_task import FleetTask

    task = FleetTask.PAPER.get_task({"max_steps": 40})
    experiment = _experiment(tmp_path, task)
    assert experiment.group_map == {"follower": ["follower_0", "follower_1"]}
    experiment.run()
    assert experiment.n_iters_performed == 2 and experiment.total_frames == 320
    experiment.evaluate()
    results = list(tmp_path.rglob("*.json"))
    assert results, "BenchMARL wrote no results JSON"
    data = json.loads(results[0].read_text())
    returns = [v for k, v in _walk(data) if k == "return"]
    assert returns and all(isinstance(r, (int, float)) for r in returns)


def test_task_configs_merge_over_the_defaults():
    from fleet_env.benchmarl_task import FleetTask

    task = FleetTask.RANDOM.get_task({"scenario_options": {"n_followers": 4}, "max_steps": 50})
    env = task.get_env_fun(num_envs=2, continuous_actions=True, seed=3, device="cpu")()
    assert task.max_steps(env) == 50 and task.group_map(env)["follower"] == [f"follower_{i}" for i in range(4)]
    assert set(task.observation_spec(env)["follower"].keys()) == {"observation"} and "state" in task.state_spec(env).keys()
    with pytest.raises(ValueError, match="continuous"):
        task.get_env_fun(num_envs=2, continuous_actions=False, seed=0, device="cpu")


def _walk(node, key=None):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _walk(v, k)
    elif isinstance(node, list):
        for v in node:
            yield from _walk(v, key)
    else:
        yield key, node
