"""Run a measurement with the code of an earlier commit beside today's, in one run on one machine.

``code_at(ref)`` checks the commit out into a temporary git worktree (removed afterwards) and
returns the environment that makes a subprocess import *its* ``lerobot_particle``,
``lerobot_policy_particle`` and ``gym_pour`` (``PYTHONPATH`` comes before the editable install
of this checkout), with this checkout's virtual environment and its installed packages. The
benchmarks under ``benchmarks/`` that compare before and after call their own measurement as
a subprocess under each environment, alternating, so that both see the same machine state.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def commit_of(ref: str, cwd: Path = REPO) -> str:
    return subprocess.run(["git", "rev-parse", "--short", ref], cwd=cwd, capture_output=True, text=True,
                          check=True).stdout.strip()


def code_env(root: Path) -> dict:
    """The environment of a subprocess that imports the checkout at ``root``."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(root), str(root / "envs"), *filter(None, [env.get("PYTHONPATH")])])
    env.setdefault("HF_HUB_OFFLINE", "1")
    env.setdefault("MUJOCO_GL", "egl")
    return env


@contextlib.contextmanager
def code_at(ref: str):
    """(environment, commit) of the commit ``ref`` checked out in a temporary worktree."""
    with tempfile.TemporaryDirectory(prefix="before_") as tmp:
        root = Path(tmp) / "code"
        subprocess.run(["git", "worktree", "add", "--detach", str(root), ref], cwd=REPO, check=True,
                       capture_output=True)
        try:
            yield code_env(root), commit_of(ref)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(root)], cwd=REPO, capture_output=True)


def sides(before: str):
    """[("before", env, commit), ("after", env, commit)]: the commit ``before`` and this checkout."""
    stack = contextlib.ExitStack()
    env, commit = stack.enter_context(code_at(before))
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO, capture_output=True,
                           text=True).stdout.strip()
    now = commit_of("HEAD") + ("+dirty" if dirty else "")
    return stack, [("before", env, commit), ("after", code_env(REPO), now)]


def python() -> str:
    return sys.executable
