"""Trial seeds: a function of (run seed, configuration name, trial index) and nothing else.

A trial's seed does not depend on which other configurations the run evaluates or in which
order: ``grid-eval --configurations A1->C1`` and the full grid run A1->C1's trials with the
same seeds, and trial 150 of a cell cannot collide with trial 49 of the next one (an arithmetic
seed such as ``seed * 1_000_003 + position * 101 + k`` would do both).

The seed is the first 53 bits of SHA-256 over the JSON text ``[run_seed, "A1->C1", k]``: stable
across Python versions, processes and machines (Python's ``hash()`` of a string is salted per
process), exact in any JSON reader (53 bits fit a double), and with 2**53 values two of a
million trials collide with probability about 5e-5.
"""

from __future__ import annotations

import hashlib
import json

from .errors import EvaluationError

SEED_BITS = 53


def trial_seed(run_seed: int, configuration: str, trial: int) -> int:
    """The seed of trial ``trial`` (0-based) of ``configuration`` (canonical name, e.g. "A1->C1")
    in a run seeded ``run_seed``; an integer in [0, 2**53)."""
    for name, value in (("run seed", run_seed), ("trial index", trial)):
        if isinstance(value, bool) or not isinstance(value, int):
            raise EvaluationError(f"trial_seed: {name} must be an integer, got {value!r}")
    if trial < 0:
        raise EvaluationError(f"trial_seed: trial index must be >= 0, got {trial}")
    if not isinstance(configuration, str) or not configuration:
        raise EvaluationError(f"trial_seed: configuration must be a non-empty name, got {configuration!r}")
    key = json.dumps([run_seed, configuration, trial], separators=(",", ":")).encode()
    return int.from_bytes(hashlib.sha256(key).digest()[:8], "big") >> (64 - SEED_BITS)
