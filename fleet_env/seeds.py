"""The seed ranges that keep training, model selection and the benchmark apart.

Training episodes draw from :data:`TRAIN_SEEDS` (0-499,999), evaluation during training from
:data:`EVAL_SEEDS` (500,000-999,999); benchmark episode ``k`` is reset with ``BENCHMARK_SEED_BASE + k``, so the
benchmark's ``random`` layouts (and its noise) are never trained or selected on.
"""

BENCHMARK_SEED_BASE = 1_000_000
TRAIN_SEEDS = range(0, 500_000)  # the seeds training episodes are played on
EVAL_SEEDS = range(500_000, BENCHMARK_SEED_BASE)  # evaluation during training (model selection)


def check_seed(seed, who: str = "seed"):
    """``seed`` as an int, or None, else ValueError naming ``who``: a reset seed is None or an integer >= 0
    (numpy's SeedSequence takes no negative entropy; bool is not a seed)."""
    import numpy as np

    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"{who} must be None or an integer >= 0, got {seed!r}")
    return int(seed)
