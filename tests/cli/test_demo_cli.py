"""The README's main-job command, run through the installed console script."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest


def _cli() -> list[str]:
    exe = Path(sys.executable).with_name("lerobot-particle")
    if not exe.exists():
        found = shutil.which("lerobot-particle")
        assert found, "the lerobot-particle console script is not installed (pip install -e .)"
        exe = Path(found)
    return [str(exe)]


def test_demo_prints_the_pipeline_and_is_reproducible():
    out = subprocess.run(_cli() + ["synthetic-demo", "--json", "--seed", "3", "--demos", "8"], capture_output=True, text=True, check=True)
    report = json.loads(out.stdout)
    assert report["poses"] == [100, 4, 4]
    assert 100 < report["feature_mean"]["theta_rot_deg"] < 160
    assert report["selected_mahalanobis_sq"] <= report["median_mahalanobis_sq"]
    assert abs(report["final_relative_angle_deg"] - report["feature_mean"]["theta_rel_deg"]) < 1e-6
    again = json.loads(subprocess.run(_cli() + ["synthetic-demo", "--json", "--seed", "3", "--demos", "8"],
                                      capture_output=True, text=True, check=True).stdout)
    assert again["metrics_vs_held_out"] == report["metrics_vs_held_out"]


def test_demo_text_output():
    out = subprocess.run(_cli() + ["synthetic-demo", "--demos", "5"], capture_output=True, text=True, check=True).stdout
    assert "Table 4.1 analogue" in out and "endpoint_error_m" in out


def test_unknown_command_fails_cleanly():
    out = subprocess.run(_cli() + ["fly"], capture_output=True, text=True)
    assert out.returncode == 2 and "invalid choice" in out.stderr


def test_discovery_shim_imports_the_package():
    import lerobot_policy_particle  # noqa: F401
    assert "lerobot_particle" in sys.modules


@pytest.mark.parametrize("module", ["lerobot_particle", "lerobot_particle.geometry", "lerobot_particle.planning"])
def test_lower_layers_do_not_import_lerobot_or_mujoco(module):
    code = f"import sys, {module}; bad = [m for m in ('lerobot', 'mujoco', 'torch') if m in sys.modules]; print(bad)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
