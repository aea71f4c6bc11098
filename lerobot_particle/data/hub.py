"""Push particle-track datasets to the Hugging Face hub through LeRobot's own API, with a
dataset card that says what the data is, how to install and use the plugin, the format (read
from the dataset's own ``meta/info.json``) and what was measured on it (its metadata files)."""

from __future__ import annotations

import json
from pathlib import Path

from .errors import ParticleDataError
from .prepared import PARTICLE_META_FILE, VALIDATION_DIR, feature_stats_table, load_particle_meta, particle_key
from .raw import RAW_META_FILE, load_raw_meta

#: The project's repository (pyproject's [project.urls] Repository; a test keeps them equal).
REPOSITORY_URL = "https://github.com/lerobot-particle/lerobot-particle"
DOCS = f"{REPOSITORY_URL}/blob/main/docs/data.md"
INSTALL = f'pip install "lerobot_policy_particle @ git+{REPOSITORY_URL}"'
CITATION = (f"@software{{lerobot_particle,\n  title = {{lerobot-particle: particle-trajectory diffusion policies for "
            f"LeRobot}},\n  url = {{{REPOSITORY_URL}}}\n}}")


def dataset_kind(root) -> str:
    """``"prepared"`` or ``"raw"``, from the metadata file the dataset carries."""
    root = Path(root)
    if (root / PARTICLE_META_FILE).is_file():
        return "prepared"
    if (root / RAW_META_FILE).is_file():
        return "raw"
    raise ParticleDataError(f"{root}: neither {PARTICLE_META_FILE} nor {RAW_META_FILE} found; not a particle dataset")


def _info(root) -> dict:
    path = Path(root) / "meta" / "info.json"
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ParticleDataError(f"{path}: unreadable LeRobot metadata ({exc}); is {root} a LeRobot dataset?") from None


def _shape(ft: dict) -> str:
    return f"{ft['dtype']} ({', '.join(map(str, ft['shape']))})"


def _format_table(info: dict, meanings: dict[str, str]) -> str:
    """The dataset's own features (``meta/info.json``), with a meaning for each particle key."""
    rows = ["| key | dtype (shape) | meaning |", "| --- | --- | --- |"]
    for key, ft in info["features"].items():
        if key in meanings:
            rows.append(f"| `{key}` | {_shape(ft)} | {meanings[key]} |")
    return "\n".join(rows)


def _prepared_description(root, repo_id: str) -> str:
    meta = load_particle_meta(root)
    info = _info(root)
    raw = json.loads((Path(root) / PARTICLE_META_FILE).read_text())
    n_train, n_val = len(meta.splits.get("train", [])), len(meta.splits.get("validation", []))
    mv, tg = meta.moving, meta.target
    meanings = {particle_key(mv): f"the {mv}'s cloud at t = 0, the condition P_{mv} (eq. 4.2)",
                particle_key(tg): f"the static {tg}'s cloud at t = 0",
                "action": (f"the {mv}'s whole track, frames 0..T-1 (T = {meta.T}): the trajectory X to learn"
                           + (f", flat in (timestep, particle, xyz) order: reshape to ({meta.T}, {meta.N}, 3)"
                              if meta.format_version >= 3 else ""))}
    frames = info.get("total_frames"), info.get("total_episodes")
    if meta.format_version >= 2:
        split = (f"The dataset at the repository root holds the **{n_train} training samples**, so `lerobot-train` "
                 f"trains on them alone; `{VALIDATION_DIR}/` is a LeRobot dataset of its own with the **{n_val} "
                 f"validation samples** (whole held-out demonstrations), read by `lerobot-particle validate`. "
                 f"`meta/stats.json` spans both, the range the policy fits its normalisation bounds to.")
    else:
        split = (f"All samples are at the root (format 1): pass `--dataset.episodes` = `splits.train` of "
                 f"`{PARTICLE_META_FILE}` to hold the {n_val} validation samples out.")
    source = meta.source
    made = raw.get("written_by") or {}
    made_line = (f"Written by lerobot-particle at commit `{made.get('commit', 'unknown')}` ({made.get('utc', '?')} UTC)."
                 if made else "The writing commit was not recorded (written before lerobot-particle recorded it).")
    return f"""A **prepared particle-trajectory dataset** for the `particle` policy of \
[lerobot-particle]({REPOSITORY_URL}), a LeRobot policy plugin that learns object motion from human \
RGB-D demonstrations as 3D particle tracks. One episode of **one frame per sample** — one phase \
(pick / pour / place) of one demonstration — {frames[0]} frames in {frames[1]} episodes at the root.

```bash
{INSTALL}   # LeRobot then finds --policy.type=particle and --env.type=pour itself
lerobot-train --policy.type=particle --dataset.repo_id={repo_id} --policy.device=cpu --num_workers=0 \\
  --policy.push_to_hub=false --steps=6000 --output_dir=outputs/particle
lerobot-particle validate --policy.path=outputs/particle/checkpoints/last/pretrained_model --dataset.root=<local copy>
```

### Format

{_format_table(info, meanings)}

Coordinates are metres in the {tg} frame: origin at the mean of the {tg} cloud at t = 0, world axes, \
z up; the particles are grid-ordered at t = 0 and keep that order through the track. `task` is the \
action label. The batch `lerobot-train` builds per sample is this one frame (the policy's \
`action_delta_indices` is None: the stored action already is the (T, N, 3) track).

### Splits, statistics, provenance

{split}

`{PARTICLE_META_FILE}` (format {meta.format_version}) holds N = {meta.N}, T = {meta.T}, the split and the \
per-action feature statistics of the training split (thesis Table 4.1 analogue; μ_a, Σ_a of eq. 4.8, used \
for Mahalanobis candidate selection):

```
{feature_stats_table(meta.feature_stats) if meta.feature_stats else "(no feature statistics)"}
```

Source: {source.get("kind") or (source.get("raw_source") or {}).get("kind", "unknown")}, seed {source.get("seed", "?")}. \
{made_line} Format: {DOCS}"""


def _raw_description(root, repo_id: str) -> str:
    meta = load_raw_meta(root)
    info = _info(root)
    src = meta.source
    meanings = {}
    for obj in meta.objects:
        meanings[particle_key(obj)] = f"the {obj}'s tracked particles, `{meta.frame}` frame (metres, z up); NaN where invalid"
        meanings[f"{particle_key(obj)}.valid"] = "False where the tracker lost the particle or depth was invalid"
    for key in info["features"]:
        if key.startswith("observation.images."):
            meanings[key] = "RGB"
        elif key.startswith("observation.depth."):
            meanings[key] = "depth, metres"
    return f"""A **raw particle-track dataset** of [lerobot-particle]({REPOSITORY_URL}): one episode per \
human demonstration ({info.get("total_episodes")} episodes, {info.get("total_frames")} frames at \
{info.get("fps")} fps) with per-frame particle tracks of {", ".join(meta.objects)}; the task string is the \
phase label (pick / pour / place). Source: {src.get("kind", "unknown")} ({src.get("env") or src.get("tracker", "")}).

```bash
{INSTALL}
lerobot-particle prepare --raw <local copy> --output data/prepared   # -> the policy's training dataset
```

### Format

{_format_table(info, meanings)}

`{RAW_META_FILE}` holds the camera (intrinsics, Brown-Conrady distortion, hand-eye extrinsics) and the \
tracker's noise model. Format: {DOCS}"""


def dataset_description(root, repo_id: str = "<repo_id>") -> str:
    """Markdown for the card: what the data is, install and use, its format and provenance."""
    return _prepared_description(root, repo_id) if dataset_kind(root) == "prepared" else _raw_description(root, repo_id)


def push_particle_dataset(root, repo_id: str, *, private: bool = False, tags: list[str] | None = None) -> str:
    """Upload the dataset at ``root`` as ``repo_id`` with LeRobot's ``push_to_hub`` (every file,
    the validation split's folder too) and this plugin's dataset card; returns the kind."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from ..errors import hub_errors

    kind = dataset_kind(root)
    description = dataset_description(root, repo_id)
    ds = LeRobotDataset(repo_id, root=root)
    with hub_errors(repo_id, "push"):
        ds.push_to_hub(tags=["lerobot-particle", f"particle-{kind}", *(tags or [])], private=private,
                       license="apache-2.0", dataset_description=description, url=REPOSITORY_URL,
                       paper="Particle-based Object-centric Motion Policy Learning (the thesis this plugin implements)",
                       citation_bibtex=CITATION)
    return kind
