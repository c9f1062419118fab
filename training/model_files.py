"""Learned followers as data: the network's weights in safetensors, everything else in JSON; never a pickle.

A model folder holds

* ``policy.safetensors``: the state dict of SB3's ``ActorCriticPolicy`` (actor, critic, ``log_std``);
* ``model.json``: what is needed to rebuild and use it, read as plain JSON: ``format``, ``algo``, the env
  it was trained on (``env``: the env's name and package version, the observation ``size``, ``low``,
  ``high`` and ``layout`` {term: [start, stop]}), the ``architecture`` (``net_arch``, activation), the
  observation ``normalizer`` (mean, var, count, epsilon, clip, std floor; the reward's running statistics
  for training to go on) and the weights' SHA-256 (a model.json paired with other weights is refused).

Loading builds the network from ``model.json`` and fills it from the safetensors file: no code is run from
the files. Models saved before this format (``model.zip``, ``vecnormalize.pkl``: pickles, which can run code
when loaded) are refused with the command that converts one you trust: ``fleet-env convert-model PATH``
(:func:`convert_legacy`, which reads only the zip's weights, with ``torch.load(weights_only=True)``, the
network's widths from their shapes, and the statistics through an unpickler that builds nothing but numpy
arrays and attribute records, of which it takes only the checked fields it knows).
"""

from __future__ import annotations

import hashlib
import io
import json
import pickle
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fleet_env._files import signals_deferred, write_atomic
from fleet_env._version import ENV_NAME
from fleet_env.actions import MODES

FORMAT = "fleet-env/policy-1"
WEIGHTS, META = "policy.safetensors", "model.json"
LEGACY = ("model.zip", "vecnormalize.pkl")
#: SB3's MlpPolicy activation (the only one the loader builds)
ACTIVATION = "tanh"


class ModelFileError(ValueError):
    """A model folder that is missing, pickled, inconsistent or of another format (the message says which)."""


@dataclass(frozen=True)
class Normalizer:
    """The observation scaling of a model: z = clip((obs - mean) / max(sqrt(var + epsilon), std_floor),
    -clip, clip), as :class:`training.common.FlooredVecNormalize` applies it in training."""

    mean: np.ndarray
    var: np.ndarray
    count: float
    epsilon: float
    clip: float
    std_floor: np.ndarray

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return scale(obs, self.mean, self.var, self.epsilon, self.std_floor, self.clip)


def floored_std(var, epsilon: float, std_floor) -> np.ndarray:
    """The scaling's std: sqrt(var + epsilon), never below ``std_floor``."""
    return np.maximum(np.sqrt(var + epsilon), std_floor)


def scale(obs, mean, var, epsilon: float, std_floor, clip: float) -> np.ndarray:
    """The floored observation scaling (one place: training's VecNormalize and the loaded models use it)."""
    return np.clip((obs - mean) / floored_std(var, epsilon, std_floor), -clip, clip)


@dataclass
class SavedModel:
    """A loaded model: the SB3 policy (``torch.nn.Module``), its observation scaling (or None) and model.json."""

    policy: object
    normalizer: Normalizer | None
    meta: dict


# ---------------------------------------------------------------------------------------------- saving
def _floats(a) -> list:
    return np.asarray(a, dtype=np.float64).tolist()  # JSON keeps a float64 exactly (shortest repr)


def normalizer_json(vec) -> dict | None:
    """The statistics of a (floored) VecNormalize as JSON data, or None without one."""
    if vec is None:
        return None
    out = {"mean": _floats(vec.obs_rms.mean), "var": _floats(vec.obs_rms.var), "count": float(vec.obs_rms.count),
           "epsilon": float(vec.epsilon), "clip": float(vec.clip_obs), "std_floor": _floats(vec.std_floor),
           "norm_reward": bool(vec.norm_reward), "gamma": float(vec.gamma), "clip_reward": float(vec.clip_reward)}
    if vec.norm_reward:
        out["ret"] = {"mean": float(np.asarray(vec.ret_rms.mean)), "var": float(np.asarray(vec.ret_rms.var)), "count": float(vec.ret_rms.count)}
    return out


def restore_normalizer(vec, data: dict, observations_only: bool = False) -> None:
    """Put saved statistics (:func:`normalizer_json`) back into a VecNormalize (its obs_rms object is kept,
    so frozen statistics stay frozen); with ``observations_only`` the reward's are left as they are."""
    vec.obs_rms.mean = np.asarray(data["mean"], dtype=np.float64)
    vec.obs_rms.var = np.asarray(data["var"], dtype=np.float64)
    vec.obs_rms.count = float(data["count"])
    if not observations_only and "ret" in data:
        vec.ret_rms.mean, vec.ret_rms.var, vec.ret_rms.count = (np.float64(data["ret"][k]) for k in ("mean", "var", "count"))


def save_model(out: str | Path, policy, vec, algo: str, env_info: dict) -> Path:
    """Save ``policy`` (SB3's ActorCriticPolicy) with the statistics of ``vec`` (a floored VecNormalize or
    None) into the folder ``out`` (created): the weights, then model.json, each written under a temporary
    name and renamed, with signals held between the two renames."""
    from safetensors.torch import save as to_bytes

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    weights = to_bytes({k: v.detach().cpu().contiguous() for k, v in policy.state_dict().items()})
    arch = policy.net_arch
    meta = {"format": FORMAT, "algo": algo, "env": env_info,
            "architecture": {"net_arch": dict(arch) if isinstance(arch, dict) else list(arch), "activation": ACTIVATION},
            "action": {"shape": list(policy.action_space.shape), "low": _floats(policy.action_space.low), "high": _floats(policy.action_space.high)},
            "normalizer": normalizer_json(vec), "weights_sha256": hashlib.sha256(weights).hexdigest()}
    text = json.dumps(meta, indent=1, allow_nan=False)
    with signals_deferred():
        write_atomic(out / WEIGHTS, weights)
        write_atomic(out / META, text)
    return out


def env_info(venv_or_space, layout: dict | None = None, action_mode: str | None = None) -> dict:
    """model.json's ``env`` entry: the env's name and package version and the observation it takes
    and the action mapping (``venv_or_space``: an SB3 VecEnv or an observation Box; ``layout``: {term: slice};
    ``action_mode``: :class:`fleet_env.actions.ActionConfig`'s ``mode``, read from the env where not given)."""
    from fleet_env._version import __version__

    space = getattr(venv_or_space, "observation_space", venv_or_space)
    info = {"name": ENV_NAME, "package_version": __version__, "observation_size": int(np.prod(space.shape)),
            "observation_low": _floats(space.low), "observation_high": _floats(space.high)}
    inner = getattr(venv_or_space, "unwrapped", venv_or_space)
    if layout is None:
        layout = getattr(inner, "observation_layout", None)
    if layout is not None:
        info["observation_layout"] = {k: [s.start, s.stop] for k, s in layout.items()}
    mode = action_mode or getattr(getattr(inner, "action_map", None), "mode", None)
    if mode is not None:
        info["action_mode"] = mode  # (:mod:`fleet_env.actions`: a policy's actions mean nothing under the other mapping)
    return info


# --------------------------------------------------------------------------------------------- loading
def load_model(path: str | Path) -> SavedModel:
    """The model saved in the folder ``path`` (see the module docstring); :class:`ModelFileError` for a
    folder with no model, a pickled one, or files that do not belong together."""
    import torch
    from gymnasium import spaces
    from safetensors.torch import load as from_bytes
    from stable_baselines3.common.policies import ActorCriticPolicy

    path = Path(path)
    meta_file = path / META
    if not meta_file.exists():
        legacy = [name for name in LEGACY if (path / name).exists()]
        if legacy:
            raise ModelFileError(f"{path} holds a pickled model ({', '.join(legacy)}): loading a pickle can run code, so it is "
                                 f"not loaded; if you trust where it came from, convert it with `fleet-env convert-model {path}`")
        raise ModelFileError(f"no trained model at {path} (expected {meta_file} and {path / WEIGHTS})")
    try:
        meta = json.loads(meta_file.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelFileError(f"{meta_file} is not a model description (JSON): {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ModelFileError(f"{meta_file} is not a {FORMAT} model description (format {meta.get('format') if isinstance(meta, dict) else None!r})")
    try:
        weights = (path / WEIGHTS).read_bytes()
    except OSError as exc:
        raise ModelFileError(f"cannot read the weights of {path}: {exc}") from None
    if hashlib.sha256(weights).hexdigest() != meta.get("weights_sha256"):
        raise ModelFileError(f"{path / WEIGHTS} is not the weights {meta_file} describes (SHA-256 differs): the folder mixes two saves")
    try:
        env, arch, action = meta["env"], meta["architecture"], meta["action"]
        _check_meta(meta_file, env, arch, action, meta.get("normalizer"))
        obs_space = spaces.Box(np.asarray(env["observation_low"], np.float32), np.asarray(env["observation_high"], np.float32), dtype=np.float32)
        act_space = spaces.Box(np.asarray(action["low"], np.float32), np.asarray(action["high"], np.float32), dtype=np.float32)
        policy = ActorCriticPolicy(obs_space, act_space, lambda _progress: 0.0, net_arch=arch["net_arch"], activation_fn=torch.nn.Tanh)
        policy.load_state_dict(from_bytes(weights), strict=True)
        norm = meta.get("normalizer")
        normalizer = None if norm is None else Normalizer(
            np.asarray(norm["mean"], np.float64), np.asarray(norm["var"], np.float64), float(norm["count"]), float(norm["epsilon"]),
            float(norm["clip"]), np.asarray(norm["std_floor"], np.float64))
    except ModelFileError:
        raise
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise ModelFileError(f"{path} is not a loadable model: {type(exc).__name__}: {exc}") from None
    policy.set_training_mode(False)
    return SavedModel(policy, normalizer, meta)


#: the largest network a model.json may describe (checked before anything is built)
MAX_LAYERS, MAX_WIDTH = 8, 4096


def widths_ok(widths) -> bool:
    """Whether ``widths`` is a list (or tuple) of at most :data:`MAX_LAYERS` hidden layer widths, each an
    integer in [1, :data:`MAX_WIDTH`] (the one rule for a model.json's net_arch and ``train bc --net``)."""
    return isinstance(widths, (list, tuple)) and len(widths) <= MAX_LAYERS and all(
        isinstance(w, int) and not isinstance(w, bool) and 1 <= w <= MAX_WIDTH for w in widths)


def _check_meta(meta_file: Path, env: dict, arch: dict, action: dict, norm: dict | None) -> None:
    """model.json's parts agree with each other and describe what the loader builds, or ModelFileError."""
    def bad(what: str):
        return ModelFileError(f"{meta_file}: {what}")

    if env.get("name") != ENV_NAME:
        raise bad(f"a model of the env {env.get('name')!r}, not {ENV_NAME}")
    size = env.get("observation_size")
    if isinstance(size, bool) or not isinstance(size, int) or not 1 <= size <= 100_000:
        raise bad(f"observation_size must be an integer in [1, 100000], got {size!r}")
    for key in ("observation_low", "observation_high"):
        if not (isinstance(env.get(key), list) and len(env[key]) == size):
            raise bad(f"env.{key} must list {size} numbers")
    if env.get("action_mode") not in MODES:
        raise bad(f"env.action_mode must be one of {list(MODES)} (the action mapping it was trained with), got {env.get('action_mode')!r}")
    layout = env.get("observation_layout", {})
    stops = sorted((v[0], v[1]) for v in layout.values()) if isinstance(layout, dict) and all(
        isinstance(v, list) and len(v) == 2 and all(isinstance(i, int) for i in v) for v in layout.values()) else None
    if stops is None or (stops and (stops[0][0] != 0 or stops[-1][1] != size or any(a[1] != b[0] for a, b in zip(stops, stops[1:])))):
        raise bad(f"observation_layout must cover the observation's {size} values, each term's [start, stop] in turn")
    if arch.get("activation") != ACTIVATION:
        raise bad(f"unknown activation {arch.get('activation')!r}")
    net = arch.get("net_arch")
    layers = [net] if isinstance(net, list) else list(net.values()) if isinstance(net, dict) and set(net) <= {"pi", "vf"} else None
    if layers is None or not all(isinstance(l, list) and widths_ok(l) for l in layers):
        raise bad(f"net_arch must be a list (or pi/vf lists) of at most {MAX_LAYERS} layer widths in [1, {MAX_WIDTH}], got {net!r}")
    if action.get("shape") != [2] or len(action.get("low", ())) != 2 or len(action.get("high", ())) != 2:
        raise bad("the action must be 2 numbers (the env's (speed, steering) action)")
    if norm is not None:
        for key in ("mean", "var", "std_floor"):
            if not (isinstance(norm.get(key), list) and len(norm[key]) == size):
                raise bad(f"normalizer.{key} must list {size} numbers")


# --------------------------------------------------------------------------- converting a trusted old model
class _Record:
    """What an old pickle's objects become: their saved plain attributes, no behaviour. Names that are not
    plain identifiers (dunders such as ``__array_interface__``, which numpy would read as a pointer) are
    refused; the converter then reads only the fields it knows, checked by :func:`_stats_of`."""

    def __setstate__(self, state):
        state = state if isinstance(state, dict) else {"state": state}
        bad = [k for k in state if not (isinstance(k, str) and k.isidentifier() and not k.startswith("__"))]
        if bad:
            raise ModelFileError(f"the statistics file sets the attribute(s) {bad[:3]!r}, which a VecNormalize does not have: not converted")
        self.__dict__.update(state)


def _numpy_global(module: str, name: str):
    allowed = {("numpy._core.multiarray", "_reconstruct"), ("numpy.core.multiarray", "_reconstruct"), ("numpy", "ndarray"),
               ("numpy", "dtype"), ("numpy._core.multiarray", "scalar"), ("numpy.core.multiarray", "scalar"),
               ("numpy._core.numeric", "_frombuffer"), ("numpy.core.numeric", "_frombuffer")}
    if (module, name) in allowed:
        import importlib

        return getattr(importlib.import_module(module), name)
    return None


class _StatsUnpickler(pickle.Unpickler):
    """Reads a pickled VecNormalize building only numpy arrays and :class:`_Record` stand-ins: no class of
    the file's choosing is imported or run (numpy generators become empty records)."""

    def find_class(self, module: str, name: str):
        found = _numpy_global(module, name)
        if found is not None:
            return found
        if module.startswith("numpy.random"):
            return lambda *args, **kwargs: _Record()
        if (module, name) in {("training.common", "FlooredVecNormalize"), ("training.common", "FrozenStats"), ("stable_baselines3.common.vec_env.vec_normalize", "VecNormalize"),
                              ("stable_baselines3.common.running_mean_std", "RunningMeanStd"), ("gymnasium.spaces.box", "Box"),
                              ("collections", "OrderedDict")}:
            return _Record if name != "OrderedDict" else dict
        raise ModelFileError(f"the statistics file refers to {module}.{name}, which a VecNormalize does not hold: not converted")


def _net_arch_of(state: dict) -> dict:
    """The actor's and the critic's layer widths, read from an ActorCriticPolicy's state dict."""
    widths = {}
    for part, key in (("pi", "policy_net"), ("vf", "value_net")):
        layers, i = [], 0
        while f"mlp_extractor.{key}.{i}.weight" in state:
            layers.append(int(state[f"mlp_extractor.{key}.{i}.weight"].shape[0]))
            i += 2  # (Linear, activation, Linear, ...)
        widths[part] = layers
    return widths


def convert_legacy(path: str | Path, out: str | Path | None = None, algo: str | None = None, overwrite: bool = False) -> Path:
    """Convert a trusted old model folder (``model.zip`` + ``vecnormalize.pkl``) into this format, in
    ``out`` (default: the same folder; the old files are left where they are). The observation layout is
    taken from the env its ``config.json`` names (``env_kwargs``), checked against the weights."""
    import torch

    path = Path(path)
    out = path if out is None else Path(out)
    if (out / META).exists() and not overwrite:
        raise ModelFileError(f"{out} already holds a model ({META}): choose another --out, or pass --overwrite to replace it")
    if not (path / "model.zip").exists():
        raise ModelFileError(f"no old model to convert at {path} (expected {path / 'model.zip'})")
    try:
        with zipfile.ZipFile(path / "model.zip") as z:
            state = torch.load(io.BytesIO(z.read("policy.pth")), map_location="cpu", weights_only=True)  # (the zip's other entries are never read)
    except (zipfile.BadZipFile, KeyError, pickle.UnpicklingError, RuntimeError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelFileError(f"{path / 'model.zip'}: its policy.pth is not a plain state dict of tensors (not converted): {first}") from None
    net_arch = _net_arch_of(state)  # (from the weights' shapes: SB3's default MlpPolicy states none)
    stats = None
    if (path / "vecnormalize.pkl").exists():
        with open(path / "vecnormalize.pkl", "rb") as fh:
            try:
                stats = _StatsUnpickler(fh).load()
            except (pickle.UnpicklingError, EOFError, AttributeError, TypeError, ValueError, IndexError, KeyError, MemoryError) as exc:
                if isinstance(exc, ModelFileError):
                    raise
                raise ModelFileError(f"{path / 'vecnormalize.pkl'} is not a VecNormalize's statistics (not converted): {exc}") from None
    config = json.loads((path / "config.json").read_text()) if (path / "config.json").exists() else {}
    algo = algo or config.get("algo")
    if algo not in ("bc", "ppo"):
        raise ModelFileError(f"cannot tell whether {path} is a bc or a ppo run (its config.json names no algo): pass --algo bc or --algo ppo")
    import fleet_env
    from stable_baselines3.common.policies import ActorCriticPolicy

    env = fleet_env.parallel_env("paper", **{k: v for k, v in (config.get("env_kwargs") or {}).items() if k != "seeds"})
    space = env.observation_space("follower_0")
    size = state["mlp_extractor.policy_net.0.weight"].shape[1]
    if size != space.shape[0]:
        raise ModelFileError(f"the weights take {size} observation values, the env of its config.json gives {space.shape[0]}")
    policy = ActorCriticPolicy(space, env.action_space("follower_0"), lambda _progress: 0.0, net_arch=net_arch, activation_fn=torch.nn.Tanh)
    policy.load_state_dict(state, strict=True)

    return save_model(out, policy, None if stats is None else _stats_of(stats, size), algo, env_info(space, env.observation_layout, env.action_map.mode))


def _stats_of(record, size: int):
    """The fields :func:`normalizer_json` reads, taken from an unpickled VecNormalize record and checked:
    real float arrays of ``size`` values (fresh copies), finite numbers, a bool; anything else is refused."""
    from types import SimpleNamespace

    def array(obj, name: str, n: int) -> np.ndarray:
        if type(obj) is not np.ndarray or obj.dtype.kind != "f" or obj.size != n or obj.ndim > 1 or not np.all(np.isfinite(obj)):
            raise ModelFileError(f"the statistics' {name} is not {n} finite float(s): not converted")
        return np.array(obj, dtype=np.float64).reshape(-1)

    def number(obj, name: str) -> float:
        if type(obj) is np.ndarray:
            return float(array(obj, name, 1).reshape(-1)[0])
        if isinstance(obj, (bool, np.bool_)) or not isinstance(obj, (int, float, np.integer, np.floating)) or not np.isfinite(obj):
            raise ModelFileError(f"the statistics' {name} is not a finite number: not converted")
        return float(obj)

    def rms(obj, name: str, n: int | None):
        if not isinstance(obj, _Record):
            raise ModelFileError(f"the statistics have no {name}: not converted")
        d = obj.__dict__
        if n is None:  # the return statistics: one number each
            return SimpleNamespace(mean=number(d.get("mean"), f"{name}.mean"), var=number(d.get("var"), f"{name}.var"),
                                   count=number(d.get("count"), f"{name}.count"))
        return SimpleNamespace(mean=array(d.get("mean"), f"{name}.mean", n), var=array(d.get("var"), f"{name}.var", n),
                               count=number(d.get("count"), f"{name}.count"))

    if not isinstance(record, _Record):
        raise ModelFileError("the statistics file does not hold a VecNormalize: not converted")
    d = record.__dict__
    norm_reward = d.get("norm_reward")
    if not isinstance(norm_reward, bool):
        raise ModelFileError("the statistics' norm_reward is not a bool: not converted")
    floor = d.get("std_floor")
    return SimpleNamespace(obs_rms=rms(d.get("obs_rms"), "obs_rms", size), ret_rms=rms(d.get("ret_rms"), "ret_rms", None) if norm_reward else None,
                           epsilon=number(d.get("epsilon"), "epsilon"), clip_obs=number(d.get("clip_obs"), "clip_obs"), norm_reward=norm_reward,
                           gamma=number(d.get("gamma"), "gamma"), clip_reward=number(d.get("clip_reward"), "clip_reward"),
                           std_floor=np.zeros(size) if floor is None else array(floor, "std_floor", size))
