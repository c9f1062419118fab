"""Scenario mixtures for training: several scenarios at once, each env copy drawing training seeds only.

A mixture is written as a comma- (or semicolon-) separated list of parts, or as the name of a benchmark suite
or of a mixture of suites:

* ``"paper"``: one scenario; ``"random:4"``: ``random`` with ``n_followers=4``;
* ``"paper,random:2,random:4,random:6,corridor,slalom,curves"``: seven parts;
* ``"standard"``: the scenarios of the benchmark's ``standard`` suite (the same seven parts), ideal link; a
  suite cell's label (``"random N=2"``) is accepted as a part too, so a run's recorded mixture parses back;
* ``"all"``: everything the benchmark measures, each suite cell under each of its suite's conditions
  (``standard`` and ``counts`` x ideal, latency, packet loss, localisation noise; ``stress`` x ideal): 45
  parts labelled ``"cell | condition"`` (``"random N=2 | latency 0.3 s"``; the ideal ones by the cell's
  label alone);
* a suite's or a named mixture's name as one part among others stands for its parts:
  ``"all; lane boxes, no narrow"`` is the 45 parts and that cell once more (46 parts; a part named twice
  plays its own training seeds each time, so it weighs twice).

A model trained on a suite's scenarios has seen every kind of layout it measures: the ``random`` ones on
other seeds, while the fixed layouts (``paper``, ``corridor``, ``slalom``, ``curves``) ignore the seed, so
under the ideal condition their benchmark episodes are episodes the model was trained on.

From Python a mixture can also be a list whose items are such strings or dicts of env keyword arguments
(``{"scenario": "random", "scenario_options": {"n_followers": 5}}``), built Scenarios or spec objects with
``build(rng)`` (one alone is a one-part mixture). Every part must give observations of
the same size (parameter sharing feeds every follower to one network); a mixture whose parts differ is
rejected, naming both.

Seeds (:func:`episode_seed`): copy ``k`` of ``K`` reset with base seed ``s`` plays its episode ``j`` on
seed ``(s + k + K j) mod |TRAIN_SEEDS|``: distinct for every copy and episode (until 500,000 episodes have
been played) and always inside :data:`fleet_env.benchmark.TRAIN_SEEDS`, below the evaluation and
benchmark seeds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from fleet_env.seeds import TRAIN_SEEDS
from fleet_env.suites import CONDITIONS, SUITES

#: named mixtures of several suites: every cell of each under each of its suite's conditions
MIXTURES = {"all": ("standard", "counts", "stress")}


@dataclass(frozen=True)
class Part:
    """One scenario of a mixture: a label and the env keyword arguments that build it."""

    label: str
    kwargs: dict = field(default_factory=dict)

    @property
    def scenario(self) -> str:
        return self.kwargs["scenario"]


def _cell_kwargs(cell, condition: str) -> dict:
    kwargs = {"scenario": cell.scenario, "scenario_options": dict(cell.options)}
    if CONDITIONS[condition]:
        kwargs["conditions"] = dict(CONDITIONS[condition])
    return kwargs


def _cell_label(cell, condition: str) -> str:
    return cell.label if condition == "ideal" else f"{cell.label} | {condition}"


def _suite_labels() -> dict:
    """Suite cell labels (``"random N=2"``, ``"random N=2 | latency 0.3 s"``) -> their env kwargs, so a run's
    recorded label parses back."""
    return {_cell_label(c, cond): _cell_kwargs(c, cond) for cells, _ in SUITES.values() for c in cells for cond in CONDITIONS}


def _mixture_parts(name: str) -> list[Part]:
    """The parts of the named mixture :data:`MIXTURES` ``name``: each suite's cells x its conditions, once each."""
    parts: dict[str, Part] = {}
    for suite in MIXTURES[name]:
        cells, conditions = SUITES[suite]
        for cond in conditions:
            for c in cells:
                parts.setdefault(_cell_label(c, cond), Part(_cell_label(c, cond), _cell_kwargs(c, cond)))
    return list(parts.values())


def _expand(item, common: dict) -> list[Part]:
    """The parts one item of a mixture stands for: a named mixture's or a suite's (a suite cell's own
    ``max_steps``, the tiny suite's, unless ``common`` gives one), else the one part it names."""
    name = item.strip() if isinstance(item, str) else None
    if name in MIXTURES:
        return _mixture_parts(name)
    if name in SUITES:
        cells, _ = SUITES[name]
        return [Part(c.label, {"scenario": c.scenario, "scenario_options": dict(c.options),
                               **({"max_steps": c.max_steps} if c.max_steps and "max_steps" not in common else {})}) for c in cells]
    return [_parse_item(item)]


def _parse_item(item) -> Part:
    if not isinstance(item, (str, dict)):  # a built Scenario or a spec object with build(rng)
        name = getattr(getattr(item, "scenario", item), "name", type(item).__name__)
        return Part(str(name), {"scenario": item})
    if isinstance(item, dict):
        if "scenario" not in item:
            raise ValueError(f"a mixture part given as a dict needs a 'scenario' key, got {sorted(item)}")
        kwargs = dict(item)
        opts = kwargs.get("scenario_options") or {}
        sc = kwargs["scenario"]
        name = sc if isinstance(sc, str) else getattr(getattr(sc, "scenario", sc), "name", type(sc).__name__)
        label = name + "".join(f" {k}={v}" for k, v in sorted(opts.items()))
        return Part(label, kwargs)
    if not isinstance(item, str) or not item.strip():
        raise ValueError(f"a mixture part must be a scenario name, 'name:N', a dict or a Scenario, got {item!r}")
    known = _suite_labels()
    if item.strip() in known:
        return Part(item.strip(), dict(known[item.strip()]))
    name, sep, n = item.strip().partition(":")
    if not sep:
        return Part(name, {"scenario": name})
    try:
        count = int(n)
    except ValueError:
        raise ValueError(f"mixture part {item!r}: the number after ':' is the follower count, got {n!r}") from None
    return Part(f"{name}:{count}", {"scenario": name, "scenario_options": {"n_followers": count}})


def parse(mixture, **common) -> list[Part]:
    """The parts of ``mixture`` (see the module docstring); ``common`` env keyword arguments (``max_steps``,
    ``reward``, ...) go to every part. Unknown scenarios and options fail here, naming the part."""
    from fleet_env.parallel import FleetParallelEnv

    if isinstance(mixture, str) and (mixture.strip() in _suite_labels() or mixture.strip() in MIXTURES or mixture.strip() in SUITES):
        items = [mixture.strip()]  # one name (a cell's label may hold a comma)
    elif isinstance(mixture, str):  # (a recorded label joins its parts with ";": a cell label may hold a comma)
        items = mixture.split(";") if ";" in mixture else mixture.split(",")
    elif isinstance(mixture, (list, tuple)):
        items = list(mixture)
    else:  # one dict, Scenario or spec
        items = [mixture]
    if not items:
        raise ValueError("a mixture needs at least one scenario")
    parts = [part for it in items for part in _expand(it, common)]
    parts = [Part(p.label, {**common, **p.kwargs}) for p in parts]
    sizes = {}
    for p in parts:
        try:
            env = FleetParallelEnv(**p.kwargs)
        except ValueError as exc:
            raise ValueError(f"mixture part {p.label!r}: {exc}") from None
        sizes[p.label] = env.observation_space(env.possible_agents[0]).shape
    first = parts[0].label
    for label, shape in sizes.items():
        if shape != sizes[first]:
            raise ValueError(f"mixture parts {first!r} and {label!r} have different observation sizes "
                             f"({sizes[first][0]} and {shape[0]}); parameter sharing needs one size")
    return parts


def episode_seed(base: int, copy: int, n_copies: int, episode: int, seeds: range = TRAIN_SEEDS) -> int:
    """The seed of ``episode`` (0, 1, ...) of ``copy`` among ``n_copies`` reset with ``base``: always in
    ``seeds`` (training by default; evaluation during training passes ``fleet_env.benchmark.EVAL_SEEDS``)."""
    return seeds.start + (base + copy + n_copies * episode) % len(seeds)


def label(parts: list[Part]) -> str:
    """The mixture's parts as one string that :func:`parse` reads back (joined by "; ")."""
    return "; ".join(p.label for p in parts)
