import os
import tempfile

import numpy as np
import pytest


def pytest_configure(config):
    # Minari keeps datasets under ~/.minari/datasets unless told: tests write only into temporary folders
    os.environ["MINARI_DATASETS_PATH"] = tempfile.mkdtemp(prefix="fleet-minari-")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
