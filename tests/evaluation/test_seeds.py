"""Trial seeds depend on (run seed, configuration, trial index) only."""

import os
import subprocess
import sys

import pytest

from lerobot_particle.evaluation.errors import EvaluationError
from lerobot_particle.evaluation.grid import configuration_list, trial_tasks
from lerobot_particle.evaluation.seeds import SEED_BITS, trial_seed


def test_seed_is_the_documented_hash():
    import hashlib

    digest = hashlib.sha256(b'[0,"A1->C1",3]').digest()
    assert trial_seed(0, "A1->C1", 3) == int.from_bytes(digest[:8], "big") >> (64 - SEED_BITS)
    # pinned: a report's seeds replay on any later version of the code
    assert trial_seed(0, "A1->C1", 0) == 2488247187177117


def test_seed_does_not_depend_on_the_configuration_list():
    alone = trial_tasks(0, ["A1->C1"], 4)
    after = trial_tasks(0, ["A1->B1", "A1->C1"], 4)
    assert [t.seed for t in alone] == [t.seed for t in after if t.configuration == "A1->C1"]
    assert [t.index for t in after] == list(range(8)) and [t.trial for t in after[4:]] == [0, 1, 2, 3]
    # spellings of a name are one configuration
    assert trial_tasks(0, configuration_list(["a1-c1"]), 4) == alone


def test_no_collisions_across_the_grid_many_trials_and_run_seeds():
    names = configuration_list(None)
    seeds = [t.seed for run_seed in range(4) for t in trial_tasks(run_seed, names, 500)]
    assert len(seeds) == 4 * 24 * 500 and len(set(seeds)) == len(seeds)
    assert all(0 <= s < 2**SEED_BITS for s in seeds)
    # the old scheme (seed * 1_000_003 + position * 101 + k) collided from trial 101 on
    assert trial_seed(0, "A1->B1", 101) != trial_seed(0, "A1->C1", 0)


def test_seed_is_the_same_in_another_process_with_another_hash_salt():
    code = "from lerobot_particle.evaluation.seeds import trial_seed; print(trial_seed(7, 'B2->C1', 11))"
    out = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                          env={**os.environ, "PYTHONHASHSEED": salt}).stdout.strip() for salt in ("1", "2")}
    assert out == {str(trial_seed(7, "B2->C1", 11))}


@pytest.mark.parametrize(("args", "match"), [((0, "A1->C1", -1), "trial index"), ((0.5, "A1->C1", 0), "run seed"),
                                             ((0, "", 0), "configuration"), ((0, "A1->C1", True), "trial index")])
def test_bad_seed_arguments_are_typed_errors(args, match):
    with pytest.raises(EvaluationError, match=match):
        trial_seed(*args)
