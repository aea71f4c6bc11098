"""Push particle-track datasets to the Hugging Face hub through LeRobot's own API, with a
dataset card that explains the format."""

from __future__ import annotations

from pathlib import Path

from .errors import ParticleDataError
from .prepared import PARTICLE_META_FILE, feature_stats_table, load_particle_meta
from .raw import RAW_META_FILE, load_raw_meta

DOCS = "https://github.com/lerobot-particle/lerobot-particle/blob/main/docs/data.md"


def dataset_kind(root) -> str:
    """``"prepared"`` or ``"raw"``, from the metadata file the dataset carries."""
    root = Path(root)
    if (root / PARTICLE_META_FILE).is_file():
        return "prepared"
    if (root / RAW_META_FILE).is_file():
        return "raw"
    raise ParticleDataError(f"{root}: neither {PARTICLE_META_FILE} nor {RAW_META_FILE} found; not a particle dataset")


def dataset_description(root) -> str:
    """Markdown for the card: what the arrays are, their frame and units, and provenance."""
    kind = dataset_kind(root)
    if kind == "prepared":
        meta = load_particle_meta(root)
        return (
            f"A **prepared particle-trajectory dataset** for the `particle` LeRobot policy "
            f"(lerobot-particle). One episode per sample — one phase (pick / pour / place) of one "
            f"human demonstration — with T = {meta.T} frames. Frame t holds "
            f"`observation.particles.{meta.moving}` ({meta.N}, 3) = the {meta.moving}'s particles at t, "
            f"`observation.particles.{meta.target}` ({meta.N}, 3) = the static {meta.target}, and "
            f"`action` = the {meta.moving}'s particles at t (the trajectory to learn). Coordinates are "
            f"metres in a frame centred on the {meta.target} cloud's mean (world axes, z up), grid-ordered "
            f"at t = 0; the task string is the action label.\n\n"
            f"`{PARTICLE_META_FILE}` holds N, T, the train/validation split "
            f"({len(meta.splits.get('train', []))} / {len(meta.splits.get('validation', []))} samples) and the "
            f"per-action feature statistics used for Mahalanobis candidate selection:\n\n"
            f"```\n{feature_stats_table(meta.feature_stats)}\n```\n\nFormat: {DOCS}"
        )
    meta = load_raw_meta(root)
    src = meta.source
    return (
        f"A **raw particle-track dataset** (lerobot-particle): one episode per demonstration, "
        f"per frame `observation.particles.<object>` (N, 3) float32 in the `{meta.frame}` frame (metres, "
        f"z up) with `observation.particles.<object>.valid` masks, for objects {meta.objects}; the task "
        f"string is the phase label. Source: {src.get('kind', 'unknown')} "
        f"({src.get('env') or src.get('tracker', '')}). `{RAW_META_FILE}` holds the camera "
        f"(intrinsics, distortion, hand-eye extrinsics) and the tracker noise model.\n\nFormat: {DOCS}"
    )


def push_particle_dataset(root, repo_id: str, *, private: bool = False, tags: list[str] | None = None) -> str:
    """Upload the dataset at ``root`` as ``repo_id`` with LeRobot's ``push_to_hub``; returns the kind."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    kind = dataset_kind(root)
    description = dataset_description(root)
    ds = LeRobotDataset(repo_id, root=root)
    ds.push_to_hub(tags=["lerobot-particle", f"particle-{kind}", *(tags or [])], private=private,
                   dataset_description=description)
    return kind
