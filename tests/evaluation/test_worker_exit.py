"""grid-eval's worker processes end when grid-eval's own process is killed (runner.exit_with_parent)."""

import os
import signal
import subprocess
import sys
import time

PARENT = '''
import multiprocessing, os, sys, time
from lerobot_particle.evaluation.runner import exit_with_parent

def child(parent):
    exit_with_parent(parent, every_s=0.05)
    time.sleep(60)

if __name__ == "__main__":
    p = multiprocessing.get_context("spawn").Process(target=child, args=(os.getpid(),))
    p.start()
    print(p.pid, flush=True)
    time.sleep(60)
'''


def _running(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"  # a zombie has exited
    except FileNotFoundError:
        return False


def test_a_worker_ends_when_its_parent_is_killed(tmp_path):
    script = tmp_path / "parent.py"
    script.write_text(PARENT)
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    child = int(parent.stdout.readline())
    time.sleep(1.0)  # the child is up and watching
    assert _running(child)
    os.kill(parent.pid, signal.SIGKILL)  # no handler, no cleanup: only the child's own watch can end it
    parent.wait()
    deadline = time.monotonic() + 10.0
    while _running(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _running(child)
