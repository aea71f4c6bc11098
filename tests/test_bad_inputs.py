"""The error contract (docs/errors.md), table-driven: bad input to every command of the real
CLI entry point ends in one typed error of ours, exit status 2, one line on stderr naming the
bad thing, no traceback, nothing half written and no input destroyed.

Every case runs ``lerobot_particle.cli.main(argv)`` in-process on real files (datasets,
tracker files, checkpoints made here by the real writers); a few run the console script in a
subprocess. Every case snapshots the files it could touch (the shared fixtures and its own
folder) and requires them byte-identical afterwards. Cases of commands owned elsewhere that
fail today are ``xfail(strict=True)`` with the fix they need (see ``XFAIL``).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "data"))
sys.path.insert(0, str(Path(__file__).parent / "policy"))
sys.path.insert(0, str(Path(__file__).parent))

from demo_factory import look_at, synthetic_demo

from lerobot_particle.cli import main
from lerobot_particle.data.camera import CameraModel, project_points
from lerobot_particle.errors import ParticleError, is_user_error

CLI = str(Path(sys.executable).with_name("lerobot-particle"))
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
T_NOISE_START, T_NOISE_END = "libtorchcodec", "Falling back to 'pyav'"
T_DEMO = 140  # frames of demo_factory.synthetic_demo: pick 30, pour 50 + hold 10, place 50


# ----------------------------------------------------------------------------- fixtures

def camera_model(dist=(0.09, -0.25, 0.001, -0.0005, 0.1)) -> CameraModel:
    K = np.array([[600.0, 0, 320.0], [0, 600.0, 240.0], [0, 0, 1]])
    return CameraModel(K=K, dist=np.array(dist), T_world_cam=look_at([0.0, -0.9, 0.6], [0.0, 0.1, 0.1]), width=640,
                       height=480)


def write_tapip3d(folder: Path, ep, camera: CameraModel, *, scale=1.0, K=None, extra=None, frames=None, tracks=None):
    """``<object>.npz`` per object in TAPIP3D's format (tracker world = first camera frame)."""
    folder.mkdir(parents=True, exist_ok=True)
    T_cam_world = np.linalg.inv(camera.T_world_cam)
    for obj in ("bottle", "cup"):
        pts = (ep.tracks[obj] @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]) * scale
        vis = ep.valid[obj].astype(np.float32)
        if frames is not None:
            pts, vis = pts[:frames], vis[:frames]
        if tracks is not None:
            pts, vis = pts[:, :tracks], vis[:, :tracks]
        T = len(pts)
        fields = {"coords": np.nan_to_num(pts), "visibs": vis, "intrinsics": np.repeat((camera.K if K is None else K)[None], T, 0),
                  "extrinsics": np.repeat(np.eye(4)[None], T, 0)}
        fields.update((extra or {}).get(obj, {}))
        np.savez(folder / f"{obj}.npz", **fields)


def write_spatialtracker(folder: Path, ep, camera: CameraModel, *, depth_scale=1.0, uv_scale=1.0, calib=None, visible=True):
    """``<object>.npz`` per object in SpatialTracker's (u, v, depth) format."""
    folder.mkdir(parents=True, exist_ok=True)
    for obj in ("bottle", "cup"):
        uvd = project_points(np.nan_to_num(ep.tracks[obj]), camera)
        uvd[..., :2] *= uv_scale
        uvd[..., 2] *= depth_scale
        vis = ep.valid[obj] if visible else np.zeros_like(ep.valid[obj])
        np.savez(folder / f"{obj}.npz", tracks=uvd, visibility=vis, **(calib or {}))


@pytest.fixture(scope="module")
def fx(tmp_path_factory) -> dict:
    """Real inputs, made once: a camera file, tracker folders, raw and prepared datasets, a checkpoint."""
    import torch

    torch.set_num_threads(1)
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_pre_post_processors
    from policy_helpers import make_tiny_policy

    from lerobot_particle.data.raw import write_raw_dataset
    from lerobot_particle.data.synthetic_dataset import make_synthetic_prepared_dataset

    root = tmp_path_factory.mktemp("bad_inputs")
    cam = camera_model()
    (root / "cam.json").write_text(json.dumps(cam.to_dict()))
    rng = np.random.default_rng(0)
    episodes = [synthetic_demo(rng)[0] for _ in range(3)]
    assert all(ep.num_frames == T_DEMO for ep in episodes)
    for i, ep in enumerate(episodes[:2]):
        write_tapip3d(root / f"demo{i}", ep, cam)
    write_spatialtracker(root / "st0", episodes[0], cam)
    write_raw_dataset(episodes, root / "raw", "local/raw", objects={"bottle": 60, "cup": 40}, camera=cam,
                      source={"kind": "synthetic"}, fps=30)
    make_synthetic_prepared_dataset(root / "prepared", n_demos=4, seed=0, repo_id="local/tiny")
    meta = LeRobotDatasetMetadata("local/tiny", root=root / "prepared")
    policy = make_tiny_policy(meta)
    policy.save_pretrained(root / "ckpt")
    pre, post = make_pre_post_processors(policy.config, dataset_stats=meta.stats)
    pre.save_pretrained(root / "ckpt")
    post.save_pretrained(root / "ckpt")
    assert (root / "ckpt" / "policy_preprocessor.json").is_file()
    return {"root": root, "cam": root / "cam.json", "camera": cam, "raw": root / "raw", "prepared": root / "prepared",
            "ckpt": root / "ckpt", "episodes": episodes}


# ----------------------------------------------------------------------------- helpers

def snapshot(*roots: Path) -> dict:
    """Every path under ``roots`` with its kind and content hash."""
    out = {}
    for r in roots:
        for p in [r, *sorted(r.rglob("*"))] if r.exists() else []:
            if p.is_symlink() or p.is_file():
                out[str(p)] = ("file", hashlib.sha1(p.read_bytes()).hexdigest())
            elif p.is_dir():
                out[str(p)] = ("dir", None)
    return out


def strip_noise(err: str) -> str:
    """stderr without LeRobot's logged torchcodec load failure (no FFmpeg here) and progress bars."""
    keep, noise = [], False
    for line in err.splitlines():
        if T_NOISE_START in line and not noise:
            noise = True
        if not noise and "\r" not in line and not line.startswith(("Map:", "human demos")):
            keep.append(line)
        if T_NOISE_END in line:
            noise = False
    return "\n".join(keep)


def copy_tree(src: Path, dest: Path) -> Path:
    shutil.copytree(src, dest)
    return dest


def truncate(path: Path, keep: float | int = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep) if isinstance(keep, float) else keep])


def edit_json(path: Path, **changes) -> None:
    d = json.loads(path.read_text())
    for k, v in changes.items():
        if v is DROP:
            d.pop(k, None)
        else:
            d[k] = v
    path.write_text(json.dumps(d))


DROP = object()


def cam_json(tmp: Path, name="cam.json", **changes) -> Path:
    d = camera_model().to_dict()
    for k, v in changes.items():
        if v is DROP:
            d.pop(k)
        else:
            d[k] = v
    (tmp / name).write_text(json.dumps(d))
    return tmp / name


def rot_z(deg: float) -> list:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = [0.0, 0.0, 0.5]
    return T.tolist()


# ----------------------------------------------------------------------------- the table

@dataclass
class Case:
    id: str
    argv: object  # list[str] with {root}/{tmp}/{cam}/... placeholders, or f(fx, tmp) -> list[str]
    names: tuple = ()  # substrings the one-line message must contain
    argparse: bool = False  # an argparse usage error (SystemExit 2, usage printed)
    ok: bool = False  # a correct result: exit 0 (then `check` verifies it)
    check: object = None  # f(fx, tmp, out) for ok cases
    marks: tuple = field(default_factory=tuple)


def fmt(argv, fx, tmp):
    keys = {"root": fx["root"], "tmp": tmp, "cam": fx["cam"], "raw": fx["raw"], "prepared": fx["prepared"],
            "ckpt": fx["ckpt"], "out": tmp / "out"}
    return [a.format(**{k: str(v) for k, v in keys.items()}) for a in argv]


def ingest(tmp, *demos, cam=None, fmt_="tapip3d", extra=()):
    return ["ingest", *[str(d) for d in demos], "--format", fmt_, "--camera", str(cam), "--output", str(tmp / "out"),
            *extra]


def _ing(build, cam_changes=None, fmt_="tapip3d", extra=(), n=1):
    """An ingest case: ``build(fx, tmp, ep, i)`` writes demonstration i into tmp/demo<i>."""
    def argv(fx, tmp):
        dirs = []
        for i in range(n):
            d = tmp / f"demo{i}"
            build(fx, d, fx["episodes"][i], i)
            dirs.append(d)
        cam = cam_json(tmp, **(cam_changes or {})) if cam_changes is not None else fx["cam"]
        return ingest(tmp, *dirs, cam=cam, fmt_=fmt_, extra=extra)
    return argv


def tap(**kw):
    return lambda fx, d, ep, i: write_tapip3d(d, ep, fx["camera"], **kw)


def st(**kw):
    return lambda fx, d, ep, i: write_spatialtracker(d, ep, fx["camera"], **kw)


def with_file(name, text):
    def build(fx, d, ep, i):
        write_tapip3d(d, ep, fx["camera"])
        (d / name).write_text(text)
    return build


def raw_copy(mutate):
    """A prepare case on a damaged copy of the raw dataset."""
    def argv(fx, tmp):
        raw = copy_tree(fx["raw"], tmp / "raw")
        mutate(raw)
        return ["prepare", "--raw", str(raw), "--output", str(tmp / "out"), "--val-demos", "1"]
    return argv


def prepared_copy(mutate, cmd="validate"):
    def argv(fx, tmp):
        ds = copy_tree(fx["prepared"], tmp / "prepared")
        mutate(ds)
        if cmd == "push":
            return ["push-dataset", str(ds), "--repo-id", "you/pour"]
        return ["validate", f"--policy.path={fx['ckpt']}", f"--dataset.root={ds}", "--output", str(tmp / "out")]
    return argv


def ckpt_copy(mutate, cmd="validate"):
    def argv(fx, tmp):
        ck = copy_tree(fx["ckpt"], tmp / "ckpt")
        mutate(ck)
        if cmd == "grid-eval":
            return ["grid-eval", f"--policy.path={ck}", "--protocol", "lifted", "--configurations", "A1->C1", "--trials", "1",
                    "--episode-length", "1",
                    "--output", str(tmp / "out")]
        return ["validate", f"--policy.path={ck}", f"--dataset.root={fx['prepared']}", "--output", str(tmp / "out")]
    return argv


def short_pour(fx, d, ep, i):
    """The pour's hold runs to the last frame: the automatic 'place' phase is 1 frame long."""
    n_pick, n_pour, n_hold = 30, 50, 10
    write_tapip3d(d, ep, fx["camera"], frames=n_pick + n_pour + n_hold)


def phases_json(ranges):
    return with_file("phases.json", json.dumps(ranges))


def other_policy_checkpoint(fx, tmp):
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.act.configuration_act import ACTConfig

    ck = copy_tree(fx["ckpt"], tmp / "ckpt")
    ACTConfig(device="cpu", input_features={"observation.state": PolicyFeature(FeatureType.STATE, (2,))},
              output_features={"action": PolicyFeature(FeatureType.ACTION, (2,))}).save_pretrained(ck)
    return ["validate", f"--policy.path={ck}", f"--dataset.root={fx['prepared']}", "--output", str(tmp / "out")]


def other_size_dataset(fx, tmp):
    from lerobot_particle.data.synthetic_dataset import make_synthetic_prepared_dataset

    make_synthetic_prepared_dataset(tmp / "p10", n_demos=3, seed=1, repo_id="local/p10", N=10, T=20)
    return ["validate", f"--policy.path={fx['ckpt']}", f"--dataset.root={tmp / 'p10'}", "--output", str(tmp / "out")]


def raw_meta(mutate):
    return raw_copy(lambda raw: mutate(raw / "meta" / "particle_raw.json"))


def raw_with_phases(phases_of):
    """A prepare case on a raw dataset of 3 demonstrations with other phase labels."""
    def argv(fx, tmp):
        from lerobot_particle.data.raw import RawEpisode, write_raw_dataset

        eps = []
        for ep in fx["episodes"]:
            eps.append(RawEpisode(tracks=ep.tracks, valid=ep.valid, phases=phases_of(len(ep.phases))))
        write_raw_dataset(eps, tmp / "raw", "local/raw", objects={"bottle": 60, "cup": 40}, camera=fx["camera"],
                          source={}, fps=30)
        return ["prepare", "--raw", str(tmp / "raw"), "--output", str(tmp / "out"), "--val-demos", "1"]
    return argv


def non_dataset_dir(cmd_argv):
    """``--output`` names a folder of something else, with ``--overwrite``: it must survive."""
    def argv(fx, tmp):
        (tmp / "out").mkdir()
        (tmp / "out" / "thesis.tex").write_text("precious")
        return fmt(cmd_argv, fx, tmp) + ["--overwrite"]
    return argv


def ingest_ok_without_k(fx, tmp):
    write_tapip3d(tmp / "demo0", fx["episodes"][0], fx["camera"])
    cam = cam_json(tmp, K=DROP)
    return ingest(tmp, tmp / "demo0", cam=cam)


def check_ingest_took_the_trackers_k(fx, tmp, out):
    from lerobot_particle.data.raw import load_raw_meta

    meta = load_raw_meta(out)
    np.testing.assert_allclose(meta.camera.K, fx["camera"].K)
    inv = meta.invalid
    assert set(inv) == {"pick", "pour", "place"} and inv["pick"]["bottle"]["tracks"] == 60
    assert sum(inv[p]["bottle"]["invalid_readings"] for p in inv) > 0  # the demos carry dropouts


def check_prepare_counts(fx, tmp, out):
    from lerobot_particle.data import load_particle_meta

    cleaning = load_particle_meta(out).source["cleaning"]
    assert set(cleaning) == {"pick", "pour", "place"}
    row = cleaning["pour"]["bottle"]
    assert row["tracks"] == 3 * 60 and row["kept"] + row["invalid_depth"] + row["median_outlier"] + row["far_from_mean"] == 180


def report_folder(text, name="franka_grid"):
    """A results case: ``<tmp>/runs/<name>/report.json`` holding ``text`` (a dict is written as JSON)."""
    def argv(fx, tmp):
        (tmp / "runs" / name).mkdir(parents=True)
        (tmp / "runs" / name / "report.json").write_text(text if isinstance(text, str) else json.dumps(text))
        return ["results", "--runs", str(tmp / "runs"), "--output", str(tmp / "page.md")]
    return argv


def results_with(extra, files=None):
    """A results case on a good report with ``extra`` arguments ({tmp} filled in) and ``files``
    ({name: text}) written into tmp first."""
    def argv(fx, tmp):
        for name, text in (files or {}).items():
            (tmp / name).write_text(text)
        report_folder(GOOD_REPORT)(fx, tmp)
        return ["results", "--runs", str(tmp / "runs"), *[a.format(tmp=tmp) for a in extra]]
    return argv


#: a real grid-eval report (the current default's Franka grid)
GOOD_REPORT = (Path(__file__).resolve().parents[1] / "docs" / "results" / "current" / "franka_grid" / "report.json").read_text()


def split_names(name, index, at=-1):
    """A validate case whose meta/particle.json split ``name`` names sample ``index`` at position ``at``
    (the splits' sizes unchanged)."""
    def mutate(ds):
        path = ds / "meta" / "particle.json"
        meta = json.loads(path.read_text())
        meta["splits"][name][at] = index
        path.write_text(json.dumps(meta))
    return prepared_copy(mutate)


def main_job_over(make):
    """A main-job case on an output that ``make(tmp)`` prepares."""
    def argv(fx, tmp):
        out = make(tmp)
        return ["main-job", "--output", str(out), "--resume", "--demos", "2", "--val-demos", "1"]
    return argv


VAL = ["validate", "--policy.path={ckpt}", "--dataset.root={prepared}", "--output", "{out}"]
COLLECT = ["collect", "--output", "{out}", "--demos", "1"]
PREP = ["prepare", "--raw", "{raw}", "--output", "{out}", "--val-demos", "1"]
GRID = ["grid-eval", "--policy.path={ckpt}", "--protocol", "lifted", "--configurations", "A1->C1", "--trials", "1", "--episode-length", "1",
        "--output", "{out}"]

#: Cases of commands owned elsewhere that fail today: id -> the fix they need (also in the report).
#: case id -> the fix it still needs (strict xfail); empty when every case passes.
XFAIL: dict[str, str] = {}

CASES = [
    # --- argparse itself: usage errors exit 2, --help exits 0
    Case("no-command", [], argparse=True),
    Case("unknown-command", ["bogus"], argparse=True),
    Case("collect-missing-output", ["collect"], ("--output",), argparse=True),
    Case("collect-demos-not-int", COLLECT[:3] + ["--demos", "abc"], ("--demos",), argparse=True),
    Case("ingest-format-choice", ["ingest", "d", "--format", "cotracker", "--camera", "c", "--output", "o"],
         ("--format",), argparse=True),
    Case("grid-robot-choice", ["grid-eval", "--policy.path=x", "--robot", "ur5", "--output", "o"], ("--robot",),
         argparse=True),
    Case("validate-missing-dataset", ["validate", "--policy.path=x"], ("--dataset.root",), argparse=True),
    Case("prepare-points-float", PREP + ["--points", "2.5"], ("--points",), argparse=True),
    Case("prepare-cup-centre-unknown", PREP + ["--cup-centre", "median"], ("--cup-centre", "'median'", "axis")),
    Case("collect-lost-tracks-text", COLLECT + ["--lost-tracks", "many"], ("--lost-tracks",), argparse=True),
    # --- demo
    Case("synthetic-demo-demos-0", ["synthetic-demo", "--demos", "0"], ("--demos 0",)),
    Case("synthetic-demo-demos-negative", ["synthetic-demo", "--demos", "-3"], ("--demos -3",)),
    Case("synthetic-demo-demos-2", ["synthetic-demo", "--demos", "2"], ("--demos 2", "at least 3")),
    Case("synthetic-demo-candidates-0", ["synthetic-demo", "--candidates", "0"], ("--candidates 0",)),
    Case("synthetic-demo-seed-negative", ["synthetic-demo", "--seed", "-1"], ("--seed -1",)),
    # --- validate: the checkpoint
    Case("validate-relative-missing-ckpt", ["validate", "--policy.path", "../nonexist/ckpt", "--dataset.root={prepared}"],
         ("../nonexist/ckpt", "no such checkpoint")),
    Case("validate-absolute-missing-ckpt", ["validate", "--policy.path={tmp}/nope", "--dataset.root={prepared}"],
         ("nope", "no such checkpoint")),
    Case("validate-hub-id-offline", ["validate", "--policy.path=nobody/no_such_model", "--dataset.root={prepared}"],
         ("nobody/no_such_model", "HF_HUB_OFFLINE")),
    Case("validate-ckpt-is-file", ["validate", "--policy.path={cam}", "--dataset.root={prepared}"], ("cam.json", "a file")),
    Case("validate-ckpt-empty-folder", lambda fx, tmp: (tmp / "e").mkdir() or
         ["validate", f"--policy.path={tmp / 'e'}", f"--dataset.root={fx['prepared']}"], ("config.json", "not found")),
    Case("validate-config-truncated", ckpt_copy(lambda ck: truncate(ck / "config.json", 50)), ("config.json", "JSON")),
    Case("validate-config-not-object", ckpt_copy(lambda ck: (ck / "config.json").write_text("[1, 2]")),
         ("config.json", "type")),
    Case("validate-config-no-type", ckpt_copy(lambda ck: edit_json(ck / "config.json", type=DROP)), ("config.json", "type")),
    Case("validate-config-type-unknown", ckpt_copy(lambda ck: edit_json(ck / "config.json", type="bogus")),
         ("config.json", "bogus")),
    Case("validate-config-field-mistyped", ckpt_copy(lambda ck: edit_json(ck / "config.json", n_particles="many")),
         ("config.json", "n_particles")),
    Case("validate-config-field-unknown", ckpt_copy(lambda ck: edit_json(ck / "config.json", colour="red")),
         ("config.json", "colour")),
    Case("validate-config-value-invalid", ckpt_copy(lambda ck: edit_json(ck / "config.json", n_particles=1)),
         ("config.json", "n_particles")),
    Case("validate-config-binary", ckpt_copy(lambda ck: (ck / "config.json").write_bytes(b"\xff\xfe\x00garbage")),
         ("config.json",)),
    Case("validate-weights-missing", ckpt_copy(lambda ck: (ck / "model.safetensors").unlink()), ("model.safetensors",)),
    Case("validate-weights-truncated", ckpt_copy(lambda ck: truncate(ck / "model.safetensors")),
         ("model.safetensors", "truncated")),
    Case("validate-weights-header-cut", ckpt_copy(lambda ck: truncate(ck / "model.safetensors", 20)),
         ("model.safetensors",)),
    Case("validate-weights-empty", ckpt_copy(lambda ck: (ck / "model.safetensors").write_bytes(b"")),
         ("model.safetensors",)),
    Case("validate-weights-text", ckpt_copy(lambda ck: (ck / "model.safetensors").write_text("not weights")),
         ("model.safetensors",)),
    Case("validate-weights-folder", ckpt_copy(lambda ck: ((ck / "model.safetensors").unlink(),
                                                           (ck / "model.safetensors").mkdir())), ("model.safetensors",)),
    Case("validate-other-policy-type", other_policy_checkpoint, ("act", "particle")),
    # --- validate: the dataset
    Case("validate-dataset-missing", VAL[:2] + ["--dataset.root={tmp}/nope"], ("nope", "no such dataset")),
    Case("validate-dataset-is-file", VAL[:2] + ["--dataset.root={cam}"], ("cam.json",)),
    Case("validate-dataset-is-raw", VAL[:2] + ["--dataset.root={raw}"], ("particle.json", "prepare")),
    Case("validate-dataset-empty-folder", lambda fx, tmp: (tmp / "e").mkdir() or
         ["validate", f"--policy.path={fx['ckpt']}", f"--dataset.root={tmp / 'e'}"], ("particle.json",)),
    Case("validate-particle-meta-truncated", prepared_copy(lambda d: truncate(d / "meta" / "particle.json")),
         ("particle.json", "JSON")),
    Case("validate-particle-meta-no-stats", prepared_copy(lambda d: edit_json(d / "meta" / "particle.json", feature_stats=DROP)),
         ("particle.json", "feature_stats")),
    Case("validate-info-truncated", prepared_copy(lambda d: truncate(d / "meta" / "info.json")), ("info.json",)),
    Case("validate-info-missing", prepared_copy(lambda d: (d / "meta" / "info.json").unlink()), ("info.json",)),
    Case("validate-info-no-features", prepared_copy(lambda d: edit_json(d / "meta" / "info.json", features=DROP)),
         ("info.json", "features")),
    Case("validate-data-parquet-truncated",
         prepared_copy(lambda d: truncate(next((d / "data").rglob("*.parquet")))), ("parquet", "truncated")),
    Case("validate-data-folder-missing", prepared_copy(lambda d: shutil.rmtree(d / "data")), ("data/*.parquet",)),
    Case("validate-tasks-truncated", prepared_copy(lambda d: truncate(d / "meta" / "tasks.parquet")), ("tasks.parquet",)),
    Case("validate-episodes-missing", prepared_copy(lambda d: shutil.rmtree(d / "meta" / "episodes")),
         ("meta/episodes",)),
    Case("validate-dataset-other-size", other_size_dataset, ("N=10", "N=25")),
    # --- validate: the options
    Case("validate-candidates-0", VAL + ["--candidates", "0"], ("--candidates 0",)),
    Case("validate-candidates-negative", VAL + ["--candidates", "-4"], ("--candidates -4",)),
    Case("validate-plots-negative", VAL + ["--plots", "-1"], ("--plots -1",)),
    Case("validate-seed-negative", VAL + ["--seed", "-2"], ("--seed -2",)),
    Case("validate-split-unknown", VAL + ["--split", "test"], ("'test'", "split")),
    Case("validate-actions-unknown", VAL + ["--actions", "pick,stir"], ("--actions", "stir")),
    Case("validate-actions-empty-item", VAL + ["--actions", "pick,,pour"], ("--actions",)),
    Case("validate-actions-empty", VAL + ["--actions", ""], ("--actions",)),
    Case("validate-output-is-file", VAL[:3] + ["--output", "{cam}"], ("--output", "a file")),
    Case("validate-output-in-dataset", VAL[:3] + ["--output", "{prepared}/val"], ("--output", "prepared dataset")),
    # --- collect (all checked before the simulator starts)
    Case("collect-demos-0", COLLECT[:3] + ["--demos", "0"], ("--demos", "0")),
    Case("collect-demos-negative", COLLECT[:3] + ["--demos", "-2"], ("--demos", "-2")),
    Case("collect-seed-negative", COLLECT + ["--seed", "-1"], ("--seed", "-1")),
    Case("collect-grains-0", COLLECT + ["--grains", "0"], ("--grains", "0")),
    Case("collect-workers-0", COLLECT + ["--workers", "0"], ("--workers", "0")),
    Case("collect-grains-negative", COLLECT + ["--grains", "-5"], ("--grains", "-5")),
    Case("collect-cup-unknown", COLLECT + ["--cup", "mug"], ("--cup", "mug")),
    Case("collect-bottle-unknown", COLLECT + ["--bottle", "jug"], ("--bottle", "jug")),
    Case("collect-configuration-unknown", COLLECT + ["--configurations", "Z9->A1"], ("Z9->A1",)),
    Case("collect-configuration-one-bad", COLLECT + ["--configurations", "A1->C1", "A1->A1"], ("A1->A1",)),
    Case("collect-configuration-index", COLLECT + ["--configurations", "99"], ("99",)),
    Case("collect-configurations-empty", COLLECT + ["--configurations"], ("--configurations", "empty")),
    Case("collect-lost-tracks-above-1", COLLECT + ["--lost-tracks", "2.0"], ("--lost-tracks", "2.0")),
    Case("collect-lost-tracks-negative", COLLECT + ["--lost-tracks", "-0.1"], ("--lost-tracks",)),
    Case("collect-lost-tracks-nan", COLLECT + ["--lost-tracks", "nan"], ("--lost-tracks", "nan")),
    Case("collect-depth-noise-negative", COLLECT + ["--depth-noise", "-0.001"], ("--depth-noise",)),
    Case("collect-position-jitter-too-far", COLLECT + ["--position-jitter", "0.2"], ("--position-jitter", "0.2", "[0, 0.10]")),
    Case("collect-depth-noise-mm", COLLECT + ["--depth-noise", "2"], ("--depth-noise", "millimetres")),
    Case("collect-depth-noise-inf", COLLECT + ["--depth-noise", "inf"], ("--depth-noise", "inf")),
    Case("collect-drift-huge", COLLECT + ["--drift", "1"], ("--drift",)),
    Case("collect-output-is-file", ["collect", "--output", "{cam}", "--demos", "1"], ("cam.json", "not a folder")),
    Case("collect-output-is-file-overwrite", ["collect", "--output", "{cam}", "--demos", "1", "--overwrite"],
         ("cam.json", "not a folder")),
    Case("collect-output-exists", ["collect", "--output", "{raw}", "--demos", "1"], ("already exists", "--overwrite")),
    Case("collect-output-foreign-overwrite", non_dataset_dir(COLLECT), ("not a LeRobot dataset", "nothing was deleted")),
    Case("collect-repo-id-invalid", COLLECT + ["--repo-id", "my pour data"], ("--repo-id", "my pour data")),
    Case("collect-repo-id-too-many-slashes", COLLECT + ["--repo-id", "a/b/c"], ("--repo-id", "a/b/c")),
    # --- ingest: arguments and folders
    Case("ingest-moving-not-an-object", _ing(tap(), extra=("--moving", "spoon")), ("--moving", "spoon")),
    Case("ingest-objects-twice", _ing(tap(), extra=("--objects", "bottle", "bottle")), ("--objects", "twice")),
    Case("ingest-object-name-bad", _ing(tap(), extra=("--objects", "bottle", "cup.valid")), ("cup.valid",)),
    Case("ingest-fps-0", _ing(tap(), extra=("--fps", "0")), ("--fps", "0")),
    Case("ingest-fps-negative", _ing(tap(), extra=("--fps", "-30")), ("--fps", "-30")),
    Case("ingest-repo-id-invalid", _ing(tap(), extra=("--repo-id", "bad id!")), ("--repo-id",)),
    Case("ingest-demo-missing", lambda fx, tmp: ingest(tmp, tmp / "nodemo", cam=fx["cam"]), ("nodemo", "no such")),
    Case("ingest-demo-is-file", lambda fx, tmp: ingest(tmp, fx["cam"], cam=fx["cam"]), ("cam.json", "not a folder")),
    Case("ingest-demo-twice", lambda fx, tmp: ingest(tmp, fx["root"] / "demo0", fx["root"] / "demo0", cam=fx["cam"]),
         ("demo0", "twice")),
    Case("ingest-object-file-missing", lambda fx, tmp: (tmp / "d").mkdir() or ingest(tmp, tmp / "d", cam=fx["cam"]),
         ("bottle.npz", "not found")),
    Case("ingest-output-is-demo-overwrite",
         lambda fx, tmp: ingest(tmp, fx["root"] / "demo0", cam=fx["cam"])[:-1] + [str(fx["root"] / "demo0"), "--overwrite"],
         ("demo0", "destroy")),
    Case("ingest-output-inside-demo",
         lambda fx, tmp: ingest(tmp, fx["root"] / "demo0", cam=fx["cam"])[:-1] + [str(fx["root"] / "demo0" / "raw")],
         ("inside", "demo0")),
    Case("ingest-output-is-camera-file",
         lambda fx, tmp: ingest(tmp, fx["root"] / "demo0", cam=fx["cam"])[:-1] + [str(fx["cam"]), "--overwrite"],
         ("camera file",)),
    Case("ingest-output-foreign-overwrite",
         non_dataset_dir(["ingest", "{root}/demo0", "--format", "tapip3d", "--camera", "{cam}", "--output", "{out}"]),
         ("not a LeRobot dataset",)),
    Case("ingest-output-exists", ["ingest", "{root}/demo0", "--format", "tapip3d", "--camera", "{cam}", "--output", "{raw}"],
         ("already exists",)),
    # --- ingest: the camera file
    Case("ingest-camera-missing", lambda fx, tmp: ingest(tmp, fx["root"] / "demo0", cam="nocam.json"),
         ("nocam.json", "not found")),
    Case("ingest-camera-is-folder", lambda fx, tmp: ingest(tmp, fx["root"] / "demo0", cam=fx["root"] / "demo1"),
         ("demo1", "folder")),
    Case("ingest-camera-truncated", lambda fx, tmp: (truncate(cam_json(tmp), 40), ingest(tmp, fx["root"] / "demo0",
                                                     cam=tmp / "cam.json"))[1], ("cam.json", "JSON")),
    Case("ingest-camera-list", lambda fx, tmp: ((tmp / "c.json").write_text("[]"), ingest(tmp, fx["root"] / "demo0",
                                                cam=tmp / "c.json"))[1], ("c.json", "JSON object")),
    Case("ingest-camera-no-extrinsics", _ing(tap(), {"T_world_cam": DROP}), ("T_world_cam",)),
    Case("ingest-camera-no-width", _ing(tap(), {"width": DROP}), ("width",)),
    Case("ingest-camera-width-0", _ing(tap(), {"width": 0}), ("width",)),
    Case("ingest-camera-width-text", _ing(tap(), {"width": "640px"}), ("640px",)),
    Case("ingest-camera-k-shape", _ing(tap(), {"K": [[600, 0, 320], [0, 600, 240]]}), ("K",)),
    Case("ingest-camera-k-text", _ing(tap(), {"K": "eye(3)"}), ("K",)),
    Case("ingest-camera-k-zero-focal", _ing(tap(), {"K": [[0, 0, 320], [0, 600, 240], [0, 0, 1]]}), ("focal",)),
    Case("ingest-camera-dist-3", _ing(tap(), {"dist": [0.1, 0.2, 0.3]}), ("dist",)),
    Case("ingest-camera-dist-typo", _ing(tap(), {"distortion": [0.1, -0.2, 0, 0, 0]}), ("distortion", "unknown")),
    Case("ingest-camera-extrinsics-not-rigid", _ing(tap(), {"T_world_cam": (np.eye(4) * 2).tolist()}), ("T_world_cam",)),
    Case("ingest-camera-identity-extrinsics", _ing(tap(), {"T_world_cam": np.eye(4).tolist()}), ("identity", "z-up")),
    Case("ingest-camera-looks-up", _ing(tap(), {"T_world_cam": rot_z(180)}), ("above the horizon",)),
    # --- ingest: calibration stored in the tracker files
    Case("ingest-intrinsics-mismatch", _ing(tap(K=np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]))),
         ("intrinsics", "differ")),
    Case("ingest-intrinsics-other-resolution", _ing(tap(K=np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]]))),
         ("another image size",)),
    Case("ingest-dist-zero-by-mistake", _ing(st(calib={"dist": camera_model().dist}), {"dist": [0, 0, 0, 0, 0]},
                                             fmt_="spatialtracker"), ("distortion", "differs")),
    Case("ingest-st-k-mismatch", _ing(st(calib={"K": camera_model().K * [[1.1], [1.1], [1]]}), fmt_="spatialtracker"),
         ("intrinsics",)),
    Case("ingest-st-no-dist-anywhere", _ing(st(), {"dist": DROP}, fmt_="spatialtracker"), ("dist", "[]")),
    Case("ingest-no-k-anywhere", _ing(st(), {"K": DROP}, fmt_="spatialtracker"), ("K",)),
    Case("ingest-tracker-dist-length", _ing(tap(extra={"bottle": {"dist": np.zeros(3)}, "cup": {"dist": np.zeros(3)}})),
         ("dist",)),
    # --- ingest: units, pixels, empty and invalid objects
    Case("ingest-st-depth-mm", _ing(st(depth_scale=1000.0), fmt_="spatialtracker"), ("millimetres",)),
    Case("ingest-tapip3d-coords-mm", _ing(tap(scale=1000.0)), ("millimetres",)),
    Case("ingest-st-normalised-pixels", _ing(st(uv_scale=1 / 640), fmt_="spatialtracker"), ("normalised",)),
    Case("ingest-st-other-resolution", _ing(st(uv_scale=3.0), fmt_="spatialtracker"), ("outside",)),
    Case("ingest-zero-tracks", _ing(tap(tracks=0)), ("0 tracks",)),
    Case("ingest-two-tracks", _ing(tap(tracks=2)), ("2 track",)),
    Case("ingest-all-invisible", _ing(tap(extra={"cup": {"visibs": np.zeros((T_DEMO, 40), np.float32)}})),
         ("cup.npz", "none of")),
    Case("ingest-st-all-invisible", _ing(st(visible=False), fmt_="spatialtracker"), ("none of",)),
    Case("ingest-coords-text", _ing(tap(extra={"bottle": {"coords": np.array(["a", "b"])}})), ("coords", "dtype")),
    Case("ingest-coords-2d", _ing(tap(extra={"bottle": {"coords": np.zeros((5, 3))}})), ("coords",)),
    Case("ingest-visibs-shape", _ing(tap(extra={"bottle": {"visibs": np.ones((3, 3))}})), ("visibs",)),
    Case("ingest-extrinsics-nan", _ing(tap(extra={"bottle": {"extrinsics": np.full((T_DEMO, 4, 4), np.nan)}})),
         ("extrinsics",)),
    Case("ingest-no-visibs", lambda fx, tmp: (write_tapip3d(tmp / "d", fx["episodes"][0], fx["camera"]),
                                              _rewrite_without(tmp / "d" / "cup.npz", "visibs"),
                                              ingest(tmp, tmp / "d", cam=fx["cam"]))[2], ("visibs",)),
    Case("ingest-npz-truncated", lambda fx, tmp: (write_tapip3d(tmp / "d", fx["episodes"][0], fx["camera"]),
                                                  truncate(tmp / "d" / "bottle.npz", 300),
                                                  ingest(tmp, tmp / "d", cam=fx["cam"]))[2], ("bottle.npz", "truncated")),
    Case("ingest-npz-is-text", lambda fx, tmp: (write_tapip3d(tmp / "d", fx["episodes"][0], fx["camera"]),
                                                (tmp / "d" / "cup.npz").write_text("coords,visibs"),
                                                ingest(tmp, tmp / "d", cam=fx["cam"]))[2], ("cup.npz",)),
    Case("ingest-frames-differ", _ing(lambda fx, d, ep, i: _frames_differ(fx, d, ep)), ("different numbers of frames",)),
    Case("ingest-track-count-differs", lambda fx, tmp: (write_tapip3d(tmp / "a", fx["episodes"][0], fx["camera"]),
                                                        write_tapip3d(tmp / "b", fx["episodes"][1], fx["camera"], tracks=30),
                                                        ingest(tmp, tmp / "a", tmp / "b", cam=fx["cam"]))[2],
         ("30 tracks", "60")),
    # --- ingest: phases
    Case("ingest-auto-phase-1-frame", _ing(short_pour), ("automatic", "'place'", "1 frame")),
    Case("ingest-no-pour", _ing(tap(frames=25)), ("tilts",)),
    Case("ingest-phases-1-frame", _ing(phases_json({"pick": [0, 30], "pour": [30, 139], "place": [139, 140]})),
         ("phases.json", "1 frame")),
    Case("ingest-phases-gap", _ing(phases_json({"pick": [0, 30], "pour": [31, 90], "place": [90, 140]})), ("tile",)),
    Case("ingest-phases-missing-place", _ing(phases_json({"pick": [0, 30], "pour": [30, 140]})), ("place",)),
    Case("ingest-phases-extra-label", _ing(phases_json({"pick": [0, 30], "pour": [30, 90], "place": [90, 130],
                                                        "rest": [130, 140]})), ("rest",)),
    Case("ingest-phases-list", _ing(with_file("phases.json", "[0, 30, 90]")), ("phases.json",)),
    Case("ingest-phases-truncated", _ing(with_file("phases.json", '{"pick": [0, 30], "pour"')), ("phases.json",)),
    Case("ingest-phases-text-bounds", _ing(phases_json({"pick": ["a", 30], "pour": [30, 90], "place": [90, 140]})),
         ("phases.json",)),
    Case("ingest-phases-csv-bad", _ing(with_file("phases.csv", "pick,0\npour,30,90\nplace,90,140\n")), ("phases.csv",)),
    Case("ingest-phases-past-end", _ing(phases_json({"pick": [0, 30], "pour": [30, 90], "place": [90, 400]})),
         ("400",)),
    # --- ingest: correct results
    Case("ingest-k-from-tracker", ingest_ok_without_k, ok=True, check=check_ingest_took_the_trackers_k),
    # --- prepare
    Case("prepare-raw-missing", ["prepare", "--raw", "{tmp}/nope", "--output", "{out}"], ("nope", "no such")),
    Case("prepare-raw-is-file", ["prepare", "--raw", "{cam}", "--output", "{out}"], ("cam.json", "a file")),
    Case("prepare-raw-is-prepared", ["prepare", "--raw", "{prepared}", "--output", "{out}"], ("particle_raw.json",)),
    Case("prepare-raw-empty-folder", lambda fx, tmp: (tmp / "e").mkdir() or ["prepare", "--raw", str(tmp / "e"),
                                                                             "--output", str(tmp / "out")],
         ("particle_raw.json",)),
    Case("prepare-output-is-raw-overwrite", ["prepare", "--raw", "{raw}", "--output", "{raw}", "--overwrite"],
         ("--output", "destroy")),
    Case("prepare-output-inside-raw", ["prepare", "--raw", "{raw}", "--output", "{raw}/prepared"], ("inside",)),
    Case("prepare-output-contains-raw", lambda fx, tmp: (copy_tree(fx["raw"], tmp / "p" / "raw"),
                                                         ["prepare", "--raw", str(tmp / "p" / "raw"), "--output",
                                                          str(tmp / "p"), "--overwrite"])[1], ("contains",)),
    Case("prepare-output-exists", PREP[:3] + ["--output", "{prepared}"], ("already exists",)),
    Case("prepare-output-is-file", PREP[:3] + ["--output", "{cam}", "--overwrite"], ("not a folder",)),
    Case("prepare-output-foreign-overwrite", non_dataset_dir(PREP), ("not a LeRobot dataset",)),
    Case("prepare-points-2", PREP + ["--points", "2"], ("--points", "2")),
    Case("prepare-points-0", PREP + ["--points", "0"], ("--points",)),
    Case("prepare-timesteps-1", PREP + ["--timesteps", "1"], ("--timesteps",)),
    Case("prepare-val-demos-negative", PREP[:5] + ["--val-demos", "-1"], ("--val-demos",)),
    Case("prepare-val-demos-all", PREP[:5] + ["--val-demos", "3"], ("--val-demos", "3")),
    Case("prepare-too-few-training", PREP[:5] + ["--val-demos", "2"], ("fewer than 2 training",)),
    Case("prepare-seed-negative", PREP + ["--seed", "-7"], ("--seed",)),
    Case("prepare-repo-id-invalid", PREP + ["--repo-id=-bad-"], ("--repo-id",)),
    Case("prepare-raw-meta-truncated", raw_meta(truncate), ("particle_raw.json", "JSON")),
    Case("prepare-raw-meta-list", raw_meta(lambda p: p.write_text("[]")), ("particle_raw.json",)),
    Case("prepare-raw-meta-no-objects", raw_meta(lambda p: edit_json(p, objects=DROP)), ("particle_raw.json", "objects")),
    Case("prepare-raw-meta-other-object", raw_meta(lambda p: edit_json(p, objects=["spoon"])), ("spoon",)),
    Case("prepare-raw-meta-camera-frame", raw_meta(lambda p: edit_json(p, frame="camera")), ("'camera'", "world")),
    Case("prepare-raw-meta-bad-camera", raw_meta(lambda p: edit_json(p, camera={"K": "x"})), ("particle_raw.json",)),
    Case("prepare-raw-meta-fps-text", raw_meta(lambda p: edit_json(p, fps="fast")), ("particle_raw.json",)),
    Case("prepare-raw-data-truncated", raw_copy(lambda r: truncate(next((r / "data").rglob("*.parquet")))),
         ("parquet",)),
    Case("prepare-raw-data-garbage", raw_copy(lambda r: next((r / "data").rglob("*.parquet")).write_bytes(b"PAR1xxPAR1")),
         ("parquet",)),
    Case("prepare-raw-data-missing", raw_copy(lambda r: shutil.rmtree(r / "data")), ("data/*.parquet",)),
    Case("prepare-raw-info-truncated", raw_copy(lambda r: truncate(r / "meta" / "info.json")), ("info.json",)),
    Case("prepare-raw-info-missing", raw_copy(lambda r: (r / "meta" / "info.json").unlink()), ("info.json",)),
    Case("prepare-raw-info-no-features", raw_copy(lambda r: edit_json(r / "meta" / "info.json", features=DROP)),
         ("features",)),
    Case("prepare-raw-tasks-truncated", raw_copy(lambda r: truncate(r / "meta" / "tasks.parquet")), ("tasks.parquet",)),
    Case("prepare-raw-episodes-missing", raw_copy(lambda r: shutil.rmtree(r / "meta" / "episodes")), ("meta/episodes",)),
    Case("prepare-raw-stats-truncated", raw_copy(lambda r: truncate(r / "meta" / "stats.json")), ("stats.json",)),
    Case("prepare-short-phase", raw_with_phases(lambda T: ["pick"] * 30 + ["pour"] * 3 + ["place"] * (T - 33)),
         ("'pour'", "3 frames")),
    Case("prepare-phase-twice", raw_with_phases(lambda T: ["pick"] * 30 + ["pour"] * 60 + ["pick"] * 10 + ["place"] * (T - 100)),
         ("'pick'", "twice")),
    Case("prepare-prints-and-stores-cleaning", PREP, ok=True, check=check_prepare_counts),
    # --- push-dataset (nothing reaches the network: every case fails before the push)
    Case("push-root-missing", ["push-dataset", "{tmp}/nope", "--repo-id", "you/pour"], ("nope",)),
    Case("push-root-is-file", ["push-dataset", "{cam}", "--repo-id", "you/pour"], ("cam.json",)),
    Case("push-root-not-particle", lambda fx, tmp: (tmp / "e").mkdir() or ["push-dataset", str(tmp / "e"), "--repo-id", "a/b"],
         ("not a particle dataset",)),
    Case("push-repo-id-invalid", ["push-dataset", "{prepared}", "--repo-id", "bad repo id"], ("--repo-id", "bad repo id")),
    Case("push-repo-id-empty", ["push-dataset", "{prepared}", "--repo-id", ""], ("--repo-id",)),
    Case("push-data-truncated", prepared_copy(lambda d: truncate(next((d / "data").rglob("*.parquet"))), cmd="push"),
         ("parquet",)),
    Case("push-meta-truncated", prepared_copy(lambda d: truncate(d / "meta" / "particle.json"), cmd="push"),
         ("particle.json",)),
    # --- grid-eval (owned by the evaluation; fixes listed in XFAIL)
    Case("grid-configuration-unknown", GRID[:2] + ["--configurations", "Z9->A1", "--output", "{out}"], ("Z9->A1",)),
    Case("grid-policy-override-unknown", GRID + ["--policy-override", "bogus=1"], ("bogus",)),
    Case("grid-policy-override-no-equals", GRID + ["--policy-override", "bogus"], ("--policy-override", "bogus")),
    Case("grid-trials-0", GRID[:4] + ["--trials", "0", "--output", "{out}"], ("trials",)),
    Case("grid-episode-length-0", GRID[:6] + ["--episode-length", "0", "--output", "{out}"], ("episode length",)),
    Case("grid-nonexistent-ckpt", ["grid-eval", "--policy.path={tmp}/nope", "--output", "{out}"], ("nope",)),
    Case("grid-truncated-safetensors", ckpt_copy(lambda ck: truncate(ck / "model.safetensors"), cmd="grid-eval"),
         ("model.safetensors",)),
    Case("grid-no-processors", ckpt_copy(lambda ck: (ck / "policy_preprocessor.json").unlink(), cmd="grid-eval"),
         ("policy_preprocessor.json",)),
    Case("grid-output-is-file", GRID[:-1] + ["{cam}"], ("--output",)),
    Case("grid-start-lift", GRID + ["--start-lift", "5"], ("start_lift",)),
    # --- results on reports that are not what it reads
    Case("results-report-not-json", report_folder("{not json"), ("report.json", "grid-eval")),
    Case("results-report-no-meta", report_folder({"summary": {}, "trials": []}), ("report.json", "'meta'")),
    Case("results-report-no-summary", report_folder({"meta": {}, "trials": []}), ("report.json", "'summary'")),
    Case("results-report-a-list", report_folder("[1, 2]"), ("report.json", "not a grid-eval report")),
    Case("results-unknown-split-name", report_folder(GOOD_REPORT, name="my_franka_run"),
         ("my_franka_run", "no split name", "franka_grid")),
    Case("results-runs-is-empty", lambda fx, tmp: (tmp / "runs").mkdir() or ["results", "--runs", str(tmp / "runs"),
                                                                             "--output", str(tmp / "p.md")],
         ("no <split>/report.json",)),
    Case("results-output-is-folder", results_with(["--output", "{tmp}"]), ("--output", "a folder")),
    Case("results-readme-missing", results_with(["--output", "{tmp}/p.md", "--readme", "{tmp}/nope.md"]),
         ("--readme", "nope.md")),
    Case("results-readme-no-markers", results_with(["--output", "{tmp}/p.md", "--readme", "{tmp}/R.md"],
                                                   files={"R.md": "# no table here\n"}), ("--readme", "headline-table:start")),
    Case("results-validation-not-json", results_with(["--output", "{tmp}/p.md", "--validation", "{tmp}/v.json"],
                                                     files={"v.json": "{"}), ("v.json", "validate")),
    # --- outputs that are no plain new folder
    Case("collect-output-dot", ["collect", "--output", ".", "--demos", "1"], (".", "the working folder")),
    Case("collect-output-dot-slash", ["collect", "--output", "./", "--demos", "1"], ("the working folder",)),
    Case("collect-output-parent", ["collect", "--output", "..", "--demos", "1"], ("..", "above the working folder")),
    Case("collect-output-root", ["collect", "--output", "/", "--demos", "1", "--overwrite"], ("above the working folder",)),
    Case("prepare-output-dot", ["prepare", "--raw", "{raw}", "--output", ".", "--val-demos", "1", "--overwrite"],
         ("the working folder",)),
    Case("record-output-dot", ["record-robot-demos", "--output", ".", "--demos", "1"], ("the working folder",)),
    Case("main-job-output-is-file", ["main-job", "--output", "{cam}"], ("cam.json", "a file, not a folder")),
    Case("main-job-output-below-file", ["main-job", "--output", "{cam}/run"], ("cam.json", "a file, not a folder")),
    Case("main-job-resume-empty-raw", main_job_over(lambda tmp: (tmp / "run" / "raw").mkdir(parents=True) or tmp / "run"),
         ("--resume", "raw", "no complete raw dataset")),
    Case("main-job-resume-raw-without-data", main_job_over(
        lambda tmp: (tmp / "run" / "raw" / "meta").mkdir(parents=True) or tmp / "run"),
         ("--resume", "particle_raw.json", "run without --resume")),
    # --- validate on splits naming samples that are not there
    Case("validate-split-index-missing", split_names("validation", 999), ("'validation' split", "999")),
    Case("validate-split-index-negative", split_names("validation", -1, at=0), ("'validation' split", "-1")),
    Case("validate-train-split-index-missing", split_names("train", 4000), ("'train' split", "4000")),
    # --- the other commands owned elsewhere (each fails fast: nothing to run on)
    Case("results-missing-runs", ["results", "--runs", "{tmp}/nope", "--output", "{tmp}/r.md"], ("nope",)),
    Case("experiments-missing-runs", ["experiments", "--runs", "{tmp}/nope"], ("nope",)),
    Case("experiments-only-unknown", ["experiments", "--runs", "{root}", "--only", "bogus"], ("bogus",)),
    Case("baseline-eval-missing", ["baseline-eval", "--runs", "{tmp}/nope", "--baseline", "{tmp}/nope2"], ("nope",)),
    # an --output below a file makes the pipeline fail at once even where --train-steps is not checked yet
    Case("main-job-train-steps-0", ["main-job", "--output", "{cam}/run", "--train-steps", "0"], ("train",)),
    Case("main-job-val-demos", ["main-job", "--output", "{cam}/run", "--demos", "3", "--val-demos", "3"], ("val",)),
    Case("main-job-position-jitter", ["main-job", "--output", "{cam}/run", "--position-jitter", "0.5"],
         ("--position-jitter", "0.5", "[0, 0.10]")),
    Case("main-job-cup-centre", ["main-job", "--output", "{cam}/run", "--cup-centre", "median"],
         ("--cup-centre", "'median'", "axis")),
    Case("main-job-workers-0", ["main-job", "--output", "{cam}/run", "--workers", "0"], ("--workers 0", "at least 1")),
    Case("record-demos-0", ["record-robot-demos", "--output", "{out}", "--demos", "0"], ("num_demos",)),
    Case("record-image-size-0", ["record-robot-demos", "--output", "{out}", "--image-size", "0"], ("image_size",)),
    Case("record-appearance-unknown", ["record-robot-demos", "--output", "{out}", "--appearance", "neon"], ("neon",)),
    Case("record-observation-unknown", ["record-robot-demos", "--output", "{out}", "--observation", "depth"],
         ("--observation", "'depth'", "'state'"), argparse=True),
    Case("record-configuration-unknown", ["record-robot-demos", "--output", "{out}", "--configurations", "Z9->A1"],
         ("Z9->A1",)),
    Case("record-output-is-file", ["record-robot-demos", "--output", "{cam}", "--demos", "1"], ("not a folder",)),
]


def _rewrite_without(path: Path, key: str) -> None:
    with np.load(path) as f:
        fields = {k: f[k] for k in f.files if k != key}
    np.savez(path, **fields)


def _frames_differ(fx, d, ep) -> None:
    write_tapip3d(d, ep, fx["camera"])
    with np.load(d / "cup.npz") as f:
        fields = {k: f[k][:100] for k in f.files}
    np.savez(d / "cup.npz", **fields)


def _params():
    for c in CASES:
        marks = list(c.marks)
        if c.id in XFAIL:
            marks.append(pytest.mark.xfail(strict=True, reason=XFAIL[c.id]))
        yield pytest.param(c, id=c.id, marks=marks)


@pytest.mark.parametrize("case", list(_params()))
def test_bad_input(case: Case, fx, tmp_path, capsys):
    argv = case.argv(fx, tmp_path) if callable(case.argv) else fmt(case.argv, fx, tmp_path)
    capsys.readouterr()
    before = snapshot(fx["root"], tmp_path)
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse
        rc = exc.code
        assert case.argparse, f"argparse rejected {argv}"
    out, err = capsys.readouterr()
    err = strip_noise(err)
    if case.ok:
        assert rc == 0, err
        case.check(fx, tmp_path, tmp_path / "out")
        return
    assert rc == 2, (rc, err)
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines, "nothing on stderr"
    command = argv[0] if argv and not argv[0].startswith("-") else None
    prefix = f"lerobot-particle {command}: error: " if command and not case.argparse else "lerobot-particle"
    if case.argparse:
        assert lines[0].startswith("usage:") and ": error: " in lines[-1], err
    else:
        contract = [ln for ln in lines if ": error: " in ln]
        assert contract == [lines[-1]] and lines[-1].startswith(prefix), err
    for name in case.names:
        assert name in lines[-1], f"{name!r} not named in: {lines[-1]}"
    after = snapshot(fx["root"], tmp_path)
    assert after == before, "files changed: " + str(sorted(set(after.items()) ^ set(before.items()))[:6])


#: push-dataset against a hub that cannot take it: (id, HubStub refusal status or None for no hub at all, HF_HUB_OFFLINE,
#: what the one line must name)
HUB_CASES = [
    ("push-offline-mode", None, True, ("HF_HUB_OFFLINE", "unset it")),
    ("push-hub-unreachable", None, False, ("could not reach the hub", "proxy")),
    ("push-token-refused", 401, False, ("refused the token", "hf auth login")),
    ("push-repo-of-another-owner", 403, False, ("another owner", "your-name/")),
    ("push-owner-not-found", 404, False, ("no such repo or owner",)),
    ("push-hub-down", 503, False, ("HTTP 503", "try again later")),
]


@pytest.mark.parametrize(("status", "offline", "names"), [c[1:] for c in HUB_CASES], ids=[c[0] for c in HUB_CASES])
@pytest.mark.parametrize("what", ["dataset", "policy"])
def test_a_push_the_hub_cannot_take_is_one_line(what, status, offline, names, fx, tmp_path, monkeypatch, capsys):
    """The hub offline, unreachable, refusing the token or the repo: one line, exit 2, nothing changed."""
    import socket

    from hub_stub import HubStub, patched_endpoint
    from huggingface_hub import constants

    from lerobot_particle.errors import HubError

    with HubStub(refuse=status) as hub:
        endpoint = hub.endpoint
        if status is None:  # a port nothing listens on
            with socket.socket() as s:
                s.bind(("127.0.0.1", 0))
                endpoint = f"http://127.0.0.1:{s.getsockname()[1]}"
        with patched_endpoint(monkeypatch, endpoint):
            monkeypatch.setattr(constants, "HF_HUB_OFFLINE", offline)
            before = snapshot(fx["root"], tmp_path)
            if what == "dataset":
                rc = main(["push-dataset", str(fx["prepared"]), "--repo-id", "someone/pour"])
                err = strip_noise(capsys.readouterr().err).strip().splitlines()
                assert rc == 2 and len(err) == 1 and err[0].startswith("lerobot-particle push-dataset: error: someone/pour")
                line = err[0]
            else:
                from lerobot_particle.policy.checkpoint import push_particle_policy

                with pytest.raises(HubError) as info:
                    push_particle_policy(fx["ckpt"], "someone/particle")
                line = str(info.value)
                assert "\n" not in line
    for name in names:
        assert name in line, line
    assert snapshot(fx["root"], tmp_path) == before


def test_the_table_is_large():
    assert len(CASES) + len(ENV_CASES) + len(SUBPROCESS_CASES) + len(TRAIN_CASES) + 2 * len(HUB_CASES) + 1 >= 150


# ----------------------------------------------------------------------------- the environment

def _make(**kwargs):
    import gymnasium as gym

    import gym_pour  # noqa: F401

    env = gym.make("gym_pour/PourFranka-v0", **kwargs)
    env.reset(seed=0)
    return env


ENV_CASES = [
    ("env-unknown-configuration", {"configuration": "Z9->A1"}, "Z9->A1"),
    ("env-unknown-cup", {"cup": "mug"}, "mug"),
    ("env-n-grains-0", {"n_grains": 0}, "n_grains"),
    ("env-start-lift-negative", {"start_lift_m": -1}, "start_lift_m"),
    ("env-action-frame", {"action_frame": "joint"}, "action_frame"),
    ("env-position-jitter", {"position_jitter_m": 5}, "position_jitter_m"),
    ("env-n-particles-0", {"n_particles": 0}, "n_particles"),
    ("env-image-size-0", {"image_size": (0, 0)}, "image_size"),
    ("env-n-grains-bool", {"n_grains": True}, "n_grains"),
    ("env-obs-every-negative", {"obs_every": -1}, "obs_every"),
    ("env-control-hz-0", {"control_hz": 0}, "control_hz"),
]


@pytest.mark.parametrize("kwargs, name", [pytest.param(k, n, id=i, marks=[pytest.mark.xfail(strict=True, reason=XFAIL[i])]
                                                       if i in XFAIL else []) for i, k, n in ENV_CASES])
def test_env_rejects_bad_construction(kwargs, name):
    from gym_pour import PourEnvError

    with pytest.raises(PourEnvError, match=name) as exc:
        _make(**kwargs).close()
    assert is_user_error(exc.value) and "\n" not in str(exc.value)


def test_env_step_after_termination_is_an_error():
    import gymnasium as gym

    import gym_pour

    env = gym.make("gym_pour/PourHuman-v0", obs_every=0, image_size=(32, 32), n_grains=5).unwrapped
    env.reset(seed=0)
    action = env.bottle_pose()
    for _ in range(2000):
        _, _, terminated, _, _ = env.step(action)
        if terminated:
            break
    assert terminated
    with pytest.raises(gym_pour.PourEnvError, match="reset"):
        env.step(action)


# ----------------------------------------------------------------------------- real subprocesses

def _strip_env():
    return {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "OMP_NUM_THREADS": "1"}


SUBPROCESS_CASES = [
    ("sub-ingest-camera-missing", lambda fx, tmp: ingest(tmp, fx["root"] / "demo0", cam=tmp / "nocam.json"), "nocam.json"),
    ("sub-collect-lost-tracks", lambda fx, tmp: fmt(COLLECT + ["--lost-tracks", "2.0"], fx, tmp), "--lost-tracks"),
    ("sub-prepare-output-is-raw", lambda fx, tmp: fmt(["prepare", "--raw", "{raw}", "--output", "{raw}", "--overwrite"], fx, tmp),
     "destroy"),
    ("sub-validate-truncated-weights", lambda fx, tmp: ckpt_copy(lambda ck: truncate(ck / "model.safetensors"))(fx, tmp),
     "model.safetensors"),
    ("sub-argparse-usage", lambda fx, tmp: ["collect", "--demos", "x"], "argument"),
]


@pytest.mark.parametrize("argv_of, name", [pytest.param(a, n, id=i, marks=[pytest.mark.slow] if "validate" in i else [])
                                            for i, a, n in SUBPROCESS_CASES])
def test_console_script_exit_status_and_stderr(argv_of, name, fx, tmp_path):
    argv = argv_of(fx, tmp_path)
    before = snapshot(fx["root"], tmp_path)
    proc = subprocess.run([CLI, *argv], capture_output=True, text=True, env=_strip_env(), timeout=120)
    err = strip_noise(proc.stderr)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in err, err
    last = [ln for ln in err.splitlines() if ln.strip()][-1]
    assert last.startswith(f"lerobot-particle {argv[0]}: error: ") and name in last, err
    assert snapshot(fx["root"], tmp_path) == before


def test_help_exits_0():
    proc = subprocess.run([CLI, "ingest", "--help"], capture_output=True, text=True, env=_strip_env(), timeout=60)
    assert proc.returncode == 0 and "--camera" in proc.stdout and not proc.stderr.strip()


def test_only_input_errors_are_translated(tmp_path):
    """The contract translates input errors only: ``reading`` lets any other exception through
    unchanged (a bug keeps its traceback), and only ours and gym_pour's count as user errors."""
    from gym_pour import PourEnvError
    from lerobot_particle.data.errors import ParticleDataError
    from lerobot_particle.errors import reading
    from lerobot_particle.geometry import GeometryError

    with pytest.raises(ZeroDivisionError), reading(tmp_path / "f.json", "a test file"):
        _ = 1 / 0
    with pytest.raises(ParticleError, match="f.json"), reading(tmp_path / "f.json", "a test file"):
        json.loads("{")
    assert all(is_user_error(e) for e in (ParticleDataError("x"), GeometryError("x"), PourEnvError("x")))
    assert not any(is_user_error(e) for e in (TypeError("x"), KeyError("x"), ValueError("x"), RuntimeError("x")))
    assert issubclass(ParticleDataError, ValueError) and issubclass(GeometryError, ValueError)


def test_traceback_env_shows_our_error_too(monkeypatch, capsys):
    monkeypatch.setenv("LEROBOT_PARTICLE_TRACEBACK", "1")
    with pytest.raises(ParticleError, match="--demos 0"):
        main(["synthetic-demo", "--demos", "0"])


# ----------------------------------------------------------------------------- lerobot-train --policy.x=bad

TRAIN_CASES = [
    ("train-n-particles-1", "--policy.n_particles=1", "n_particles"),
    ("train-num-candidates-0", "--policy.num_candidates=0", "num_candidates"),
    ("train-backbone-unknown", "--policy.backbone=transformer9000", "backbone"),
]
def _lerobot_train(fx, out: Path, flag: str | None, root=None) -> subprocess.CompletedProcess:
    from policy_helpers import cli_env, lerobot_train_exe

    cmd = [lerobot_train_exe(), "--policy.type=particle", "--dataset.repo_id=local/tiny",
           f"--dataset.root={root or fx['prepared']}", "--policy.device=cpu", "--num_workers=0", "--policy.push_to_hub=false",
           "--steps=1", f"--output_dir={out}", "--dataset.video_backend=pyav", *([flag] if flag else [])]
    return subprocess.run(cmd, capture_output=True, text=True, env=cli_env(), timeout=300)


def _corrupt_particle_meta(fx, tmp):
    ds = copy_tree(fx["prepared"], tmp / "prepared")
    (ds / "meta" / "particle.json").write_text("{not json")
    return ds


#: lerobot-train on data the particle policy cannot train on: (id, dataset maker, what the one line names)
TRAIN_DATA_CASES = [
    ("train-on-a-raw-dataset", lambda fx, tmp: fx["raw"], ("raw particle-track dataset", "lerobot-particle prepare")),
    ("train-on-corrupt-particle-meta", _corrupt_particle_meta, ("particle.json", "invalid JSON", "prepare")),
]


@pytest.mark.slow
@pytest.mark.parametrize("make, names", [pytest.param(m, n, id=i) for i, m, n in TRAIN_DATA_CASES])
def test_lerobot_train_on_data_it_cannot_read_is_one_line(make, names, fx, tmp_path):
    """Our error, raised inside LeRobot's training script, is one line and exit 2, as in our own CLI."""
    root = make(fx, tmp_path)
    proc = _lerobot_train(fx, tmp_path / "train", None, root=root)
    err = [ln for ln in strip_noise(proc.stderr).splitlines() if ln.strip() and not ln.startswith("INFO ")]
    assert proc.returncode == 2 and "Traceback" not in strip_noise(proc.stderr), proc.stderr[-3000:]
    assert err[-1].startswith("lerobot-train: error: ") and all(n in err[-1] for n in names), err[-3:]
    assert not (tmp_path / "train").exists()


@pytest.mark.slow
def test_lerobot_train_stops_before_writing_on_a_bad_policy_field(fx, tmp_path):
    """LeRobot's own CLI (draccus) owns the exit status and the message format here; ours is
    that the config refuses the value before anything is written."""
    proc = _lerobot_train(fx, tmp_path / "train", "--policy.horizon=1")
    assert proc.returncode != 0 and "ParticleDiffusionConfig" in proc.stderr, proc.stderr[-3000:]
    assert not (tmp_path / "train").exists()


@pytest.mark.slow
@pytest.mark.parametrize("flag, name", [pytest.param(f, n, id=i) for i, f, n in TRAIN_CASES])
def test_lerobot_train_names_the_bad_policy_field(flag, name, fx, tmp_path):
    proc = _lerobot_train(fx, tmp_path / "train", flag)
    assert proc.returncode != 0 and name in strip_noise(proc.stderr), proc.stderr[-3000:]
    assert not (tmp_path / "train").exists()
