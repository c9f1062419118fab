"""The policy registry: every policy name the CLI, the benchmark and the docs know comes from here.

``register(name, maker, help)`` adds a policy made as ``maker(env)``; ``register_prefix(prefix, loader,
help)`` adds a family ``prefix:PATH`` made as ``loader(env, path)`` (the :mod:`training` package registers
``bc:`` and ``ppo:`` when it is imported). ``make_policy(name, env)`` builds one; ``names()`` lists them
all (``prefix:PATH`` for the families), in registration order.
"""

from __future__ import annotations

from typing import Callable

_POLICIES: dict[str, tuple[Callable, str]] = {}
_PREFIXES: dict[str, tuple[Callable, str]] = {}


def register(name: str, maker: Callable, help: str = "") -> None:
    if ":" in name:
        raise ValueError(f"policy names cannot contain ':' (that marks a prefix:PATH family), got {name!r}")
    _POLICIES[name] = (maker, help)


def register_prefix(prefix: str, loader: Callable, help: str = "") -> None:
    _PREFIXES[prefix] = (loader, help)


def names() -> list[str]:
    """Every registered policy name, then each family as ``prefix:PATH``."""
    return list(_POLICIES) + [f"{p}:PATH" for p in _PREFIXES]


def describe() -> dict[str, str]:
    """{name: one-line help} of every registered policy and family."""
    return {**{n: h for n, (_, h) in _POLICIES.items()}, **{f"{p}:PATH": h for p, (_, h) in _PREFIXES.items()}}


def make_policy(name: str, env):
    """The policy ``name`` (a registered name or ``prefix:PATH``) for ``env``."""
    if not isinstance(name, str):
        raise ValueError(f"a policy name must be a string, got {type(name).__name__}")
    prefix, sep, path = name.partition(":")
    if sep:
        if prefix not in _PREFIXES:
            hint = (" (`import training` registers the bc:, ppo: and rllib: loaders; they need the train extra: pip install 'fleet-env[train]')"
                    if prefix in ("bc", "ppo", "rllib") else "")
            raise ValueError(f"unknown policy family {prefix!r}{hint}; valid policies: {names()}")
        if not path:
            raise ValueError(f"policy {name!r} needs a path after '{prefix}:'")
        return _PREFIXES[prefix][0](env, path)
    if name not in _POLICIES:
        raise ValueError(f"unknown policy {name!r}; valid policies: {names()}")
    return _POLICIES[name][0](env)
