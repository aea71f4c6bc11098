"""``lerobot-particle ingest-rgbd``: a simulated human demonstration exported as a TUM RGB-D
recording (``sim.export_rgbd``), tracked by the pixel tracker through the real CLI entry and
measured against the simulator's true object poses; and every bad recording refused with one
typed line, exit status 2, before anything is written."""

import importlib.util
import json
import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from lerobot_particle.cli import main
from lerobot_particle.data.raw import load_raw_episodes
from lerobot_particle.data.rgbd_recording import associate, open_rgbd_recording, write_tum_rgbd

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
PREFIX = "lerobot-particle ingest-rgbd: error: "


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """One PourHuman-v0 demonstration (A1->C1) as a recording, with its true poses per frame."""
    from lerobot_particle.sim.export_rgbd import export_human_demo

    folder = tmp_path_factory.mktemp("rgbd") / "rec0"
    truth = export_human_demo(folder, seed=0, configuration="A1->C1", n_grains=20)
    return folder, truth


def _cli(argv, capsys):
    capsys.readouterr()
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, [ln for ln in err.splitlines() if ln.strip()]


def _errors_m(track, valid, T_world_object) -> np.ndarray:
    """Each valid reading's distance to its first-frame point carried by the object's true motion."""
    motion = T_world_object @ np.linalg.inv(T_world_object[0])  # (T, 4, 4): T_k T_0^-1
    truth = np.einsum("tij,nj->tni", motion[:, :3, :3], np.nan_to_num(track[0])) + motion[:, None, :3, 3]
    keep = valid & valid[0][None]
    return np.linalg.norm(track - truth, axis=2)[keep]


def test_a_recording_is_tracked_to_the_true_motion(recording, tmp_path, capsys):
    folder, truth = recording
    rc, out, err = _cli(["ingest-rgbd", str(folder), "--output", str(tmp_path / "raw")], capsys)
    assert rc == 0, err
    T = len(truth["bottle"])
    assert f"Ingested 1 recordings ({T} frames at 20 fps)" in out and "valid readings bottle" in out
    assert "Invalid readings and tracks per phase" in out
    meta, (ep,) = load_raw_episodes(tmp_path / "raw")
    assert meta.fps == 20 and meta.objects == ["bottle", "cup"]
    src = meta.source
    assert (src["kind"], src["layout"], src["tracker"], src["depth_scale"]) == ("rgbd recording", "TUM RGB-D",
                                                                                "PixelTracker", 5000.0)
    assert src["pixel_tracker"]["window_px"] > 0 and src["fps_from"] == "timestamps"
    ranges = json.loads((folder / "phases.json").read_text())
    assert ep.phases == [p for p in ("pick", "pour", "place") for _ in range(*ranges[p])]
    assert ep.tracks["bottle"].shape == (T, 160, 3) and ep.tracks["cup"].shape == (T, 120, 3)
    cup = _errors_m(ep.tracks["cup"], ep.valid["cup"], truth["cup"])
    bottle = _errors_m(ep.tracks["bottle"], ep.valid["bottle"], truth["bottle"])
    assert np.median(cup) < 0.004 and np.percentile(cup, 90) < 0.008, (np.median(cup), np.percentile(cup, 90))
    assert np.median(bottle) < 0.010, np.median(bottle)
    assert cup.size > 0.3 * ep.valid["cup"].size and bottle.size > 0.2 * ep.valid["bottle"].size


def test_without_phases_json_the_phases_come_from_the_motion_or_one_line_asks_for_it(recording, tmp_path, capsys):
    folder, _ = recording
    rec = tmp_path / "rec"
    shutil.copytree(folder, rec)
    ranges = json.loads((rec / "phases.json").read_text())
    (rec / "phases.json").unlink()
    rc, _, err = _cli(["ingest-rgbd", str(rec), "--output", str(tmp_path / "raw")], capsys)
    if rc == 0:
        _, (ep,) = load_raw_episodes(tmp_path / "raw")
        assert abs(ep.phases.index("pour") - ranges["pour"][0]) <= 4
        assert abs(ep.phases.index("place") - ranges["place"][0]) <= 4
    else:  # the tracks of a fast tilt can leave no bottle track valid throughout
        assert rc == 2 and len(err) == 1 and err[0].startswith(PREFIX) and "phases.json" in err[0], err
        assert not (tmp_path / "raw").exists() and not (tmp_path / "raw.partial").exists()


def test_frames_are_associated_by_nearest_timestamp():
    colour = [0.0, 0.033, 0.066, 0.1]
    depth = [0.2, 0.07, 0.001, 0.036, 0.09]  # unsorted, one extra, offsets < 0.02 s
    assert associate(colour, depth) == [(0, 2), (1, 3), (2, 1), (3, 4)]
    assert associate([0.0, 0.1], [0.05]) == []  # 0.05 s apart: no pair


def test_millimetre_depth_round_trips_with_depth_scale_1000(recording, tmp_path):
    folder, _ = recording
    src = open_rgbd_recording(folder)
    frames = [f for _, f in zip(range(3), src.frames())]
    write_tum_rgbd(tmp_path / "mm", [f[0] for f in frames], [f[1] for f in frames], 30, src.camera, src.masks,
                   depth_scale=1000)
    back = open_rgbd_recording(tmp_path / "mm", depth_scale=1000)
    assert back.fps() == 30 and back.num_frames == 3
    for (rgb, depth), (rgb2, depth2) in zip(frames, back.frames()):
        np.testing.assert_array_equal(rgb, rgb2)
        ok = (depth > 0) & (depth < 65.0)
        assert np.abs(depth2[ok] - depth[ok]).max() <= 0.0005 + 1e-6


# ----------------------------------------------------------------------------- bad recordings

def _first(rec: Path, listing: str, k: int = 0) -> Path:
    lines = [ln for ln in (rec / listing).read_text().splitlines() if ln and not ln.startswith("#")]
    return rec / lines[k].split()[1]


def _edit_lines(rec: Path, listing: str, edit) -> None:
    lines = (rec / listing).read_text().splitlines()
    body = [ln for ln in lines if ln and not ln.startswith("#")]
    (rec / listing).write_text("\n".join([ln for ln in lines if ln.startswith("#")] + edit(body)) + "\n")


def _shift(body: list[str], dt: float) -> list[str]:
    return [f"{float(ln.split()[0]) + dt:.6f} {ln.split()[1]}" for ln in body]


def _camera(rec: Path, **fields) -> None:
    d = json.loads((rec / "camera.json").read_text())
    if "cx" in fields:
        d["K"][0][2] = fields.pop("cx")
    d.update(fields)
    (rec / "camera.json").write_text(json.dumps(d))


def _unlink(*paths: Path) -> list:
    for p in paths:
        p.unlink()
    return []


#: (id, break the copied recording -> extra CLI arguments, what the one line must name)
BAD = [
    ("depth-frames-missing", lambda r: _unlink(*(_first(r, "depth.txt", k) for k in (3, 4, 5))),
     ("3 of the", "depth frames listed in depth.txt are missing")),
    ("depth-folder-missing", lambda r: shutil.rmtree(r / "depth") or [], ("depth.txt are missing",)),
    ("rgb-txt-missing", lambda r: _unlink(r / "rgb.txt"), ("rgb.txt: not found", "timestamp filename")),
    ("depth-txt-missing", lambda r: _unlink(r / "depth.txt"), ("depth.txt: not found",)),
    ("counts-differ", lambda r: _edit_lines(r, "depth.txt", lambda b: b[:-1]) or [],
     ("colour frames but depth.txt", "depth frames")),
    ("not-associated", lambda r: _edit_lines(r, "depth.txt", lambda b: _shift(b, 0.05)) or [],
     ("no depth frame within 0.02 s", "same clock")),
    ("depth-scale-wrong", lambda r: ["--depth-scale", "100"], ("--depth-scale 100", "likely --depth-scale 5000")),
    ("depth-scale-metres", lambda r: ["--depth-scale", "1"], ("outside 0.1..20 m", "likely --depth-scale 5000")),
    ("depth-8-bit", lambda r: cv2.imwrite(str(_first(r, "depth.txt", 7)), np.full((240, 320), 50, np.uint8)) and [],
     ("8-bit", "16-bit single-channel")),
    ("mask-empty", lambda r: cv2.imwrite(str(r / "masks" / "cup.png"), np.zeros((240, 320), np.uint8)) and [],
     ("cup.png", "covers nothing")),
    ("mask-other-size", lambda r: cv2.imwrite(str(r / "masks" / "bottle.png"), np.full((120, 160), 255, np.uint8))
     and [], ("bottle.png", "160 x 120 mask", "320 x 240")),
    ("mask-missing", lambda r: _unlink(r / "masks" / "cup.png"), ("cup.png", "no mask for object 'cup'")),
    ("mask-missing-for-an-object-asked-for", lambda r: ["--objects", "bottle", "cup", "spoon", "--particles", "50"],
     ("spoon.png", "no mask for object 'spoon'")),
    ("principal-point-outside", lambda r: _camera(r, cx=400.0) or [], ("camera.json", "principal point (400")),
    ("camera-size-differs", lambda r: _camera(r, width=640, height=480) or [],
     ("320 x 240 pixels", "camera.json says 640 x 480")),
    ("camera-json-missing", lambda r: _unlink(r / "camera.json"), ("camera.json", "not found")),
    ("moving-not-an-object", lambda r: ["--moving", "spoon"], ("--moving", "spoon")),
    ("output-inside-recording", lambda r: ["--output", str(r / "raw")], ("lies inside", "recording folder")),
    ("sam-without-the-extra", lambda r: ["--masks", "sam"],
     ("lerobot-policy-particle[perception]", "the weights go at", "sam_b.pt"),
     pytest.mark.skipif(importlib.util.find_spec("ultralytics") is not None, reason="the perception extra is installed")),
]


def _snapshot(root: Path) -> dict:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*")}


@pytest.mark.parametrize(("breaks", "names"), [pytest.param(*c[1:3], id=c[0], marks=c[3:]) for c in BAD])
def test_a_bad_recording_is_one_line_and_nothing_is_written(breaks, names, recording, tmp_path, capsys):
    rec = tmp_path / "rec"
    shutil.copytree(recording[0], rec)
    extra = breaks(rec)
    before = _snapshot(rec)
    out = tmp_path / "out"
    rc, _, err = _cli(["ingest-rgbd", str(rec), "--output", str(out), *extra], capsys)
    assert rc == 2 and len(err) == 1 and err[0].startswith(PREFIX), err
    for name in names:
        assert name in err[0], f"{name!r} not named in: {err[0]}"
    assert not out.exists() and not out.with_name("out.partial").exists()
    assert not (rec / "raw").exists() and _snapshot(rec) == before
