"""``lerobot-particle ingest`` on tracker files written here (TAPIP3D / SpatialTrackerV2 format)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from demo_factory import synthetic_demo

from lerobot_particle.data import ParticleDataError
from lerobot_particle.data.perception import seed_pixels_in_mask
from lerobot_particle.data.raw import load_raw_episodes

CLI = [str(Path(sys.executable).with_name("lerobot-particle"))]


def write_demo(folder: Path, ep, camera, cut_cup: int = 0):
    """Tracks in the tracker's own world frame (= the first camera frame here)."""
    folder.mkdir(parents=True)
    T_cam_world = np.linalg.inv(camera.T_world_cam)
    for obj in ("bottle", "cup"):
        pts = ep.tracks[obj] @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
        pts = pts[: len(pts) - cut_cup] if obj == "cup" else pts
        T = len(pts)
        np.savez(folder / f"{obj}.npz", coords=np.nan_to_num(pts), visibs=ep.valid[obj][:T].astype(np.float32),
                 intrinsics=np.repeat(camera.K[None], T, 0), extrinsics=np.repeat(np.eye(4)[None], T, 0))


@pytest.mark.slow
def test_ingest_two_demos_with_automatic_phases(tmp_path, camera):
    rng = np.random.default_rng(0)
    truths = []
    for i in range(2):
        ep, bounds = synthetic_demo(rng)
        write_demo(tmp_path / f"demo{i}", ep, camera)
        truths.append((ep, bounds))
    (tmp_path / "cam.json").write_text(json.dumps(camera.to_dict()))
    out = subprocess.run(CLI + ["ingest", str(tmp_path / "demo0"), str(tmp_path / "demo1"), "--format", "tapip3d",
                                "--camera", str(tmp_path / "cam.json"), "--output", str(tmp_path / "raw")],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    meta, episodes = load_raw_episodes(tmp_path / "raw")
    assert meta.source["tracker"] == "tapip3d" and len(episodes) == 2
    for (ep, (pour_start, place_start)), back in zip(truths, episodes):
        v = ep.valid["bottle"]
        np.testing.assert_allclose(back.tracks["bottle"][v], ep.tracks["bottle"][v], atol=1e-5)  # back in our world
        assert abs(back.phases.index("pour") - pour_start) <= 12 and abs(back.phases.index("place") - place_start) <= 8


def test_ingest_rejects_objects_of_different_length(tmp_path, camera):
    ep, _ = synthetic_demo(np.random.default_rng(1))
    write_demo(tmp_path / "demo0", ep, camera, cut_cup=5)
    (tmp_path / "cam.json").write_text(json.dumps(camera.to_dict()))
    out = subprocess.run(CLI + ["ingest", str(tmp_path / "demo0"), "--format", "tapip3d", "--camera",
                                str(tmp_path / "cam.json"), "--output", str(tmp_path / "raw")],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 2 and "different numbers of frames" in out.stderr
    assert not (tmp_path / "raw").exists()


def test_empty_mask_is_a_clear_error():
    with pytest.raises(ParticleDataError, match="non-empty"):
        seed_pixels_in_mask(np.zeros((20, 30), bool), 10)
    pix = seed_pixels_in_mask(np.pad(np.ones((10, 10), bool), 5), 25)
    assert pix.shape == (25, 2) and (pix >= 5).all() and (pix < 15).all()
