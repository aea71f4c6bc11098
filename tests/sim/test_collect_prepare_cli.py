"""The real pipeline through the console script: MuJoCo human demos -> raw -> prepared."""

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lerobot_particle.data import load_particle_meta
from lerobot_particle.data.phases import segment_phases
from lerobot_particle.data.raw import load_raw_episodes

CLI = [str(Path(sys.executable).with_name("lerobot-particle"))]
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    root = tmp_path_factory.mktemp("collect")
    raw = root / "raw"
    out = subprocess.run(CLI + ["collect", "--output", str(raw), "--demos", "4", "--seed", "5", "--grains", "20",
                                "--workers", "2"], capture_output=True, text=True, env=ENV, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Wrote 4 demonstrations" in out.stdout and "2 worker process(es)" in out.stdout
    return root, raw


@pytest.mark.slow
def test_each_demonstration_is_the_same_for_any_workers_and_count(collected, tmp_path):
    """Demonstration i depends on (seed, i) only: 3 demos recorded in this process are the first
    3 of the 4 recorded by 2 worker processes, number for number."""
    _, raw = collected
    alone = tmp_path / "raw"
    out = subprocess.run(CLI + ["collect", "--output", str(alone), "--demos", "3", "--seed", "5", "--grains", "20",
                                "--workers", "1"], capture_output=True, text=True, env=ENV, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    _, four = load_raw_episodes(raw)
    _, three = load_raw_episodes(alone)
    assert len(three) == 3
    for a, b in zip(three, four[:3], strict=True):
        assert a.phases == b.phases
        for name in ("bottle", "cup"):
            np.testing.assert_array_equal(a.valid[name], b.valid[name])
            np.testing.assert_array_equal(a.tracks[name], b.tracks[name])
    assert not np.array_equal(four[0].tracks["cup"][0], four[1].tracks["cup"][0], equal_nan=True)  # demos differ


def test_collect_writes_an_honest_raw_dataset(collected):
    _, raw = collected
    meta, episodes = load_raw_episodes(raw)
    assert meta.source["kind"] == "simulation" and meta.camera is not None
    assert meta.source["tracker"] == "PixelTracker" and meta.source["image_hw"] == [240, 320]
    tracking = meta.source["tracking"]  # against the simulator's truth
    assert tracking["bottle"]["median_mm"] < 5 and tracking["bottle"]["p95_mm"] < 20
    assert tracking["cup"]["median_mm"] < 5 and 0.3 < tracking["bottle"]["valid_share"] < 1.0
    assert len(episodes) == 4
    for ep in episodes:
        assert ep.phases[0] == "pick" and ep.phases[-1] == "place" and "pour" in ep.phases
        v = ep.valid["bottle"]
        assert 0.2 < v.mean() < 1.0  # occlusions, invalid depth, lost tracks and unused reserve particles
        assert v[0].sum() >= 50 and not v[0].all()  # a reserve is kept back at the first frame
        assert np.isnan(ep.tracks["bottle"][~v]).all()


def test_automatic_phases_agree_with_the_demonstrator(collected):
    _, raw = collected
    _, episodes = load_raw_episodes(raw)
    for ep in episodes:
        seg = segment_phases(ep.tracks["bottle"], ep.valid["bottle"])
        truth_pour = ep.phases.index("pour")
        truth_place = ep.phases.index("place")
        assert abs(seg.pour_start - truth_pour) <= 4, (seg, truth_pour)
        assert abs(seg.place_start - truth_place) <= 4, (seg, truth_place)


def test_prepare_cli_makes_a_training_dataset(collected):
    root, raw = collected
    prepared = root / "prepared"
    out = subprocess.run(CLI + ["prepare", "--raw", str(raw), "--output", str(prepared), "--val-demos", "1"],
                         capture_output=True, text=True, env=ENV, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Table 4.1 analogue" in out.stdout
    meta = load_particle_meta(prepared)
    assert len(meta.splits["validation"]) == 3 and len(meta.splits["train"]) == 9
    pour = meta.feature_stats["pour"]
    assert 90 < math.degrees(pour.mean[1]) < 160  # the pour ends tilted (thesis Table 4.1: 135 deg)
    assert 0.1 < pour.mean[0] < 0.4
    pick = meta.feature_stats["pick"]
    assert math.degrees(pick.mean[1]) < 20


def test_prepare_refuses_to_overwrite(collected):
    root, raw = collected
    (root / "exists").mkdir()
    out = subprocess.run(CLI + ["prepare", "--raw", str(raw), "--output", str(root / "exists")],
                         capture_output=True, text=True, env=ENV, timeout=600)
    assert out.returncode == 2 and "already exists" in out.stderr
