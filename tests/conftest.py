import os
import shutil
import tempfile

# Every test dataset is loaded through `datasets`, which caches an Arrow copy of each parquet file
# it reads under ~/.cache/huggingface/datasets and never removes it (on the development machine
# that folder had grown to 5.2 GB in 2464 entries, and a CI install then ran out of disk). Tests,
# and the CLIs they start (which inherit the environment), cache under one temporary folder
# instead, removed when the session ends. Set before anything imports `datasets`, which reads
# the variable at import time.
_DATASETS_CACHE = tempfile.mkdtemp(prefix="lerobot_particle_tests_hf_datasets_")
os.environ.setdefault("HF_DATASETS_CACHE", _DATASETS_CACHE)

import numpy as np  # noqa: E402
import pytest  # noqa: E402


def pytest_sessionfinish(session, exitstatus):
    shutil.rmtree(_DATASETS_CACHE, ignore_errors=True)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)

