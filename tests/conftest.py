import os
import tempfile

import numpy as np
import pytest


def pytest_configure(config):
    # Minari keeps datasets under ~/.minari/datasets unless told: tests write only into temporary folders
    config._fleet_minari = tempfile.mkdtemp(prefix="fleet-minari-")
    os.environ["MINARI_DATASETS_PATH"] = config._fleet_minari


def pytest_unconfigure(config):
    import shutil

    shutil.rmtree(getattr(config, "_fleet_minari", ""), ignore_errors=True)  # (the folder this session made)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
