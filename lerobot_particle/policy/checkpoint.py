"""A saved policy checkpoint (``.../pretrained_model``): checked before anything loads it, loaded,
its statistics refreshed, pushed to the hub."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import torch

from ..errors import ParticleUsageError, check_repo_id, hub_errors, read_json_file, reading
from .card import CHECKPOINT_FILES, find_results, particle_model_card
from .errors import ParticlePolicyError

CHECKPOINT_FIX = "; pass a checkpoint folder written by lerobot-train (.../checkpoints/<step>/pretrained_model)"


def check_checkpoint(path, *, processors: bool = False, parse_config: bool = True,
                     policy_type: str | None = None) -> Path | str:
    """Check a policy checkpoint the user named (``--policy.path``) before anything loads it.

    A local folder must hold a JSON ``config.json`` with a policy ``type`` that LeRobot can
    parse (``parse_config``: through ``PreTrainedConfig.from_pretrained``, which imports
    LeRobot) and a complete ``model.safetensors`` (and, with ``processors``, LeRobot's
    ``policy_preprocessor.json`` and ``policy_postprocessor.json``; with ``policy_type``, the
    config's type must be that one). A path that is no local folder is accepted only as a
    well-formed hub id (``namespace/name``) that can be fetched: online, or found in the
    local cache when ``HF_HUB_OFFLINE`` is set. Raises ``ParticlePolicyError``.
    """
    p = Path(str(path)).expanduser()
    if p.exists():
        if not p.is_dir():
            raise ParticlePolicyError(f"{p}: a file, not a checkpoint folder{CHECKPOINT_FIX}")
        config = read_json_file(p / "config.json", "policy config", ParticlePolicyError, CHECKPOINT_FIX)
        if not isinstance(config, dict) or not isinstance(config.get("type"), str):
            raise ParticlePolicyError(f"{p / 'config.json'}: no policy 'type' field; not a LeRobot policy config{CHECKPOINT_FIX}")
        if policy_type is not None and config["type"] != policy_type:
            raise ParticlePolicyError(f"{p / 'config.json'}: a checkpoint of policy type {config['type']!r}, not {policy_type!r}"
                                      f"{CHECKPOINT_FIX}")
        if parse_config:
            import lerobot.policies.factory  # noqa: F401  (registers LeRobot's policy types)
            from lerobot.configs.policies import PreTrainedConfig

            # ValueError / TypeError here: LeRobot rejecting the file's content (an unregistered type, ...)
            with reading(p / "config.json", "not a valid policy config", ParticlePolicyError, CHECKPOINT_FIX,
                         also=(ValueError, TypeError)):
                PreTrainedConfig.from_pretrained(p)
        weights = p / "model.safetensors"
        if not weights.is_file():
            raise ParticlePolicyError(f"{weights}: not found; the checkpoint has no weights (an interrupted save?){CHECKPOINT_FIX}")
        from safetensors import safe_open

        with reading(weights, "not a complete safetensors file (truncated or corrupt?)", ParticlePolicyError,
                     CHECKPOINT_FIX), safe_open(str(weights), "np") as f:
            f.keys()
        if processors:
            for name in ("policy_preprocessor.json", "policy_postprocessor.json"):
                read_json_file(p / name, "LeRobot processor config", ParticlePolicyError,
                               "; checkpoints written by lerobot-train carry their processors")
        return p
    text = str(path)
    if text.startswith((".", "/", "~")) or text.count("/") != 1 or (os.sep != "/" and os.sep in text):
        raise ParticlePolicyError(f"{text}: no such checkpoint folder{CHECKPOINT_FIX}")
    try:
        check_repo_id(text, "--policy.path")
    except ParticleUsageError:
        raise ParticlePolicyError(f"{text}: no such checkpoint folder and not a hub id{CHECKPOINT_FIX}") from None
    if os.environ.get("HF_HUB_OFFLINE", "").strip().lower() in ("1", "true", "yes", "on"):
        from huggingface_hub import try_to_load_from_cache

        if not isinstance(try_to_load_from_cache(text, "config.json"), str):
            raise ParticlePolicyError(f"{text}: no such checkpoint folder, and HF_HUB_OFFLINE is set with no cached "
                                      f"download of that hub id{CHECKPOINT_FIX}")
    return text


def load_particle_policy(path, device: str = "cpu", config=None):
    """A trained particle policy from a checkpoint folder (``.../pretrained_model``) or hub id;
    ``config``: the checkpoint's config as edited by the caller (e.g. ``--policy-override``).

    A checkpoint of another policy type is a :class:`ParticlePolicyError`."""
    from lerobot.configs.policies import PreTrainedConfig

    from .modeling_particle import ParticleDiffusionPolicy

    check_checkpoint(path, policy_type="particle")
    with reading(path, "not a readable policy checkpoint", ParticlePolicyError,
                 "re-save it with save_pretrained or train it again"):
        config = config if config is not None else PreTrainedConfig.from_pretrained(path)
        if config.type != "particle":
            raise ParticlePolicyError(f"{path}: a checkpoint of policy type {config.type!r}, not 'particle'")
        config.device = device
        policy = ParticleDiffusionPolicy.from_pretrained(path, config=config)
    policy.to(device)
    policy.eval()
    return policy


def refresh_statistics(policy_path, dataset_root, output) -> dict:
    """Write to ``output`` the checkpoint at ``policy_path`` with its feature statistics re-read
    from the prepared dataset at ``dataset_root`` (the one it was trained on; N, T and the cup
    frame are checked): the weights, the normalisation bounds, the config and the processors
    are copied unchanged. A checkpoint trained before a statistic was kept (the pour point)
    gains it without retraining. Returns, per action, whether μ_a, Σ_a stayed the same and the
    pour point's mean (cm) now kept."""
    from .modeling_particle import ParticleDiffusionPolicy

    src, out = Path(policy_path), Path(output)
    policy = ParticleDiffusionPolicy.from_pretrained(str(src))
    stats = policy.statistics
    before = (stats.feature_mean.clone(), stats.feature_cov.clone())
    cfg = policy.config
    stats.set_feature_stats_from_dataset(str(dataset_root), cfg.n_particles, cfg.horizon, cfg.cup_centre)
    out.mkdir(parents=True, exist_ok=True)
    for f in src.iterdir():  # the processors, train_config.json, ...: copied as they are
        if f.is_file() and f.name not in ("model.safetensors", "config.json"):
            shutil.copy2(f, out / f.name)
    policy.save_pretrained(out)
    actions = {}
    for i, label in enumerate(stats.action_labels):
        same = bool(torch.allclose(before[0][i], stats.feature_mean[i], rtol=1e-9, atol=1e-12)
                    and torch.allclose(before[1][i], stats.feature_cov[i], rtol=1e-9, atol=1e-12))
        pour = [round(100 * float(v), 2) for v in stats.pour_point_mean[i]] if int(stats.pour_point_count[i]) else None
        actions[label] = {"features_unchanged": same, "pour_point_mean_cm": pour}
    return {"output": str(out), "actions": actions}


def push_particle_policy(checkpoint, repo_id: str, *, results=None, private: bool = False) -> str:
    """Upload a checkpoint folder (``.../pretrained_model``) as model ``repo_id`` in one commit:
    its files as written by ``lerobot-train``, the result files the card shows (under
    ``results/``) and the card as ``README.md``. Returns the commit URL."""
    from huggingface_hub import CommitOperationAdd, HfApi

    checkpoint = Path(checkpoint)
    policy = load_particle_policy(checkpoint)
    cfg = None
    if (checkpoint / "train_config.json").is_file():
        from lerobot.configs.train import TrainPipelineConfig

        cfg = TrainPipelineConfig.from_pretrained(checkpoint)
    results = find_results(checkpoint) if results is None else [Path(p) for p in results]
    card = particle_model_card(policy, cfg=cfg, repo_id=repo_id, results=results)
    names = [p.name for p in checkpoint.iterdir() if p.name in CHECKPOINT_FILES or p.name.endswith(".safetensors")]
    ops = [CommitOperationAdd(path_in_repo=name, path_or_fileobj=str(checkpoint / name)) for name in sorted(names)]
    ops += [CommitOperationAdd(path_in_repo=f"results/{p.parent.name}_{p.name}", path_or_fileobj=str(p)) for p in results]
    ops.append(CommitOperationAdd(path_in_repo="README.md", path_or_fileobj=str(card).encode()))
    api = HfApi()
    with hub_errors(repo_id, "push"):
        repo = api.create_repo(repo_id=repo_id, private=private, exist_ok=True).repo_id
        info = api.create_commit(repo_id=repo, repo_type="model", operations=ops,
                                 commit_message="Upload particle policy checkpoint, results and card")
    return info.commit_url
