"""Our commands print our messages: LeRobot's ~200-line torchcodec fallback notice (torchcodec
installed, FFmpeg's libraries missing) is dropped at its logger, nothing else is."""

import subprocess
import sys
from pathlib import Path

import pytest
from policy_helpers import cli_env

NOTICE = "'torchcodec' is installed but cannot be loaded"
OPEN = """
import logging, sys
{quiet}
from lerobot.datasets.lerobot_dataset import LeRobotDataset
ds = LeRobotDataset("local/tiny", root=sys.argv[1])  # no video_backend: LeRobot picks one (the notice's source)
print("episodes", ds.meta.total_episodes)
logging.getLogger("lerobot.utils.import_utils").warning("another warning of that logger")
LeRobotDataset("local/none", root=sys.argv[1] + "/no-such-dataset")  # a real error
"""
QUIET = "from lerobot_particle.quiet import quiet_torchcodec_fallback; quiet_torchcodec_fallback()"


def _run(code: str, *args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True, env=cli_env(),
                          timeout=300)


def test_the_notice_is_dropped_and_everything_else_kept(tiny_dataset):
    proc = _run(OPEN.format(quiet=QUIET), tiny_dataset)
    assert "episodes 9" in proc.stdout
    assert NOTICE not in proc.stderr and "libtorchcodec" not in proc.stderr
    assert "another warning of that logger" in proc.stderr  # other warnings still show
    assert proc.returncode == 1 and "Traceback" in proc.stderr  # and so do real errors


@pytest.mark.slow
def test_without_the_filter_lerobot_prints_the_notice(tiny_dataset):
    loads = _run("import torchcodec").returncode == 0
    if loads:
        pytest.skip("torchcodec loads on this machine (FFmpeg present): LeRobot prints no fallback notice to drop")
    proc = _run(OPEN.format(quiet=""), tiny_dataset)
    assert NOTICE in proc.stderr and proc.stderr.count("\n") > 100  # the ~200 lines the filter removes


def test_lerobot_particle_validate_prints_no_torchcodec_notice(trained_checkpoint, tiny_dataset, tmp_path):
    exe = str(Path(sys.executable).with_name("lerobot-particle"))
    proc = subprocess.run([exe, "validate", f"--policy.path={trained_checkpoint}", f"--dataset.root={tiny_dataset}",
                           "--candidates", "2", "--plots", "0", "--output", str(tmp_path / "v")],
                          capture_output=True, text=True, env=cli_env(), timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert NOTICE not in proc.stderr and len(proc.stderr.splitlines()) < 5, proc.stderr[:2000]
