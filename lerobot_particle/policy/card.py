"""The hub model card of a particle checkpoint, and its push.

The card (``model_card_template.md``) says what the policy is, how to install the plugin, the
env it acts in, its inputs and its (7,) pose output, the model and training settings (read
from the config) and the measured results: every ``validation.json`` (``lerobot-particle
validate``) and ``report.json`` (``grid-eval``) found in or one folder under the checkpoint,
or given, with the commit and machine each file records. Nothing in it is typed by hand.
"""

from __future__ import annotations

import json
import math
from importlib.resources import files
from pathlib import Path

from .. import geometry as g
from ..data.hub import INSTALL, REPOSITORY_URL
from .errors import ParticlePolicyError

RESULT_FILES = ("validation.json", "report.json")


def find_results(folder) -> list[Path]:
    """The result files in ``folder`` or one folder below it (validate writes ``<checkpoint>/validation/``)."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    return [p for name in RESULT_FILES for p in sorted(folder.glob(name)) + sorted(folder.glob(f"*/{name}"))]


def _read(path: Path) -> dict:
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ParticlePolicyError(f"{path}: unreadable result file ({exc}); pass validate's validation.json or "
                                  "grid-eval's report.json") from None
    if not isinstance(data, dict) or not ({"variants", "mean"} <= set(data) or {"summary", "meta"} <= set(data)):
        raise ParticlePolicyError(f"{path}: neither a validation.json of `lerobot-particle validate` nor a report.json "
                                  "of `lerobot-particle grid-eval`")
    return data


def _stamp(meta: dict) -> str:
    return f"commit `{meta.get('commit', 'unknown')}`, {meta.get('machine', 'machine not recorded')}, {meta.get('utc', '?')} UTC"


def _pct(x) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f} %"


def metrics_table(summary: dict, title: str = "") -> str:
    """Markdown table: one row per Table 5.1 metric, one column per variant."""
    variants = summary["variants"]
    lines = [title] if title else []
    lines += ["| metric | " + " | ".join(variants) + " |", "|---|" + "---|" * len(variants)]
    for k in g.METRIC_NAMES:
        lines.append(f"| {k} | " + " | ".join(f"{summary['mean'][v].get(k, math.nan):.4f}" for v in variants) + " |")
    if "nearest_demonstration" in variants:
        lines.append("\nnearest_demonstration: not the policy's; the nearest training demonstration of the same action, "
                     "moved to the held-out start (what a perfect sampler of the demonstrations scores)")
    if "demonstration_mahalanobis_sq" in summary:
        lines.append(f"\nmahalanobis_sq of the held-out demonstrations themselves (the floor): "
                     f"{summary['demonstration_mahalanobis_sq']:.4f}")
    if not math.isnan(summary.get("demonstration_peak_step_rotation_deg", math.nan)):
        lines.append(f"peak_step_rotation_deg of the held-out demonstrations themselves: "
                     f"{summary['demonstration_peak_step_rotation_deg']:.4f}")
    return "\n".join(lines)


def results_markdown(paths) -> str:
    """One section per result file: validation metrics as validate's table, grid success rates."""
    parts = []
    for path in paths:
        data = _read(path)
        if "variants" in data:
            head = (f"**Validation** ({Path(path).name}): {data['count']} samples of the {data.get('split', '?')} split of "
                    f"`{data.get('dataset', '?')}`, M = {data.get('num_candidates', '?')} candidates, seed "
                    f"{data.get('seed', '?')}; {_stamp(data.get('meta', {}))}. Distances in metres, angles in degrees.")
            parts.append(head + "\n\n" + metrics_table(data))
        else:
            s, meta = data["summary"], data["meta"]
            ci = s.get("success_ci95")
            ci_text = f" [{_pct(ci[0])}–{_pct(ci[1])}] (95 % Wilson)" if ci else ""
            cells = len(data.get("per_configuration", {}))
            parts.append(
                f"**Grid evaluation** ({Path(path).name}): {meta.get('title', meta.get('robot', '?'))}. Success "
                f"{s['success']}/{s['valid_trials']} executed trials = {_pct(s['success_rate'])}{ci_text}; "
                f"{s.get('infeasible', 0)} infeasible, {s.get('sim_faults', 0)} simulation faults, {s['trials']} trials "
                f"({meta.get('trials_per_cell', '?')} per configuration, {cells} configurations); {_stamp(meta)}.")
    if not parts:
        return ("No measured results are attached to this checkpoint. `lerobot-particle validate` writes "
                "`<checkpoint>/validation/validation.json` and `lerobot-particle grid-eval --output <checkpoint>/<name>` "
                "a `report.json`; the card shows them on the next push.")
    return "\n\n".join(parts)


def _on(flag: bool) -> str:
    return "on" if flag else "off"


def _rows(pairs) -> str:
    return "| | |\n| --- | --- |\n" + "\n".join(f"| {k} | {v} |" for k, v in pairs if v is not None)


def _model_rows(policy) -> str:
    c = policy.config
    widths = c.unet1d_down_dims if c.backbone == "unet1d" else c.block_out_channels
    return _rows([
        ("backbone", f"`{c.backbone}`, widths {tuple(widths)}"),
        ("parameters", f"{sum(p.numel() for p in policy.parameters()):,}"),
        ("track", f"N = {c.n_particles} particles × T = {c.horizon} steps × (x, y, z)"),
        ("condition", f"both first-frame clouds + one-hot label → {c.condition_dim}-d (eq. 4.2), guidance scale {c.guidance_scale}"),
        ("diffusion", f"{c.num_train_timesteps} training steps, `{c.beta_schedule}` β {c.beta_start}→{c.beta_end}, "
                      f"predicts `{c.prediction_type}`"),
        ("sampler", f"{c.noise_scheduler_type}, {c.num_inference_steps} `{c.timestep_spacing}` steps"),
        ("planning", f"{c.num_candidates} candidates; Mahalanobis selection {_on(c.use_selection)}, rotation correction "
                     f"{_on(c.use_rotation_correction)}; IK feasibility filter "
                     + (f"for `{c.feasibility_arm}`" if c.feasibility_arm
                        else "off (`--policy.feasibility_arm=franka|kinova|<URDF or MJCF path>`)")),
    ])


def _training_rows(cfg, dataset_repo_id) -> str:
    if cfg is None:
        return f"Dataset `{dataset_repo_id}`; no training config was given to the card."
    opt = getattr(cfg, "optimizer", None)
    return _rows([
        ("dataset", f"`{cfg.dataset.repo_id}`"),
        ("steps", cfg.steps), ("batch size", cfg.batch_size), ("seed", cfg.seed),
        ("optimiser", f"{getattr(opt, 'type', '?')}, lr {getattr(opt, 'lr', '?')}" if opt is not None else None),
        ("scheduler", getattr(getattr(cfg, "scheduler", None), "type", None)),
    ])


def _input_rows(policy) -> list[dict]:
    c = policy.config
    rows = []
    for key in (c.moving_key, c.target_key):
        obj = key.rsplit(".", 1)[-1]
        rows.append({"key": key, "shape": "(n ≥ 3, 3) float32",
                     "meaning": f"the {obj}'s point cloud, world frame (metres, z up); resampled to N = {c.n_particles}"})
    rows.append({"key": "observation.state", "shape": "(14,) float32, optional",
                 "meaning": "tool xyz + quaternion wxyz + 7 joint angles (the env's `agent_pos`): enables the IK "
                            "feasibility filter with `--policy.feasibility_arm=franka|kinova|<URDF or MJCF path>`"})
    return rows


def particle_model_card(policy, dataset_repo_id: str | None = None, *, license: str | None = None, tags=None, cfg=None,
                        repo_id: str | None = None, results=None):
    """The ``huggingface_hub.ModelCard`` of a particle policy.

    ``results``: result files to show; by default those :func:`find_results` finds in the
    policy's ``config.pretrained_path`` and in ``cfg``'s last checkpoint.
    """
    from huggingface_hub import ModelCard, ModelCardData

    c = policy.config
    if results is None:
        folders = [c.pretrained_path] if c.pretrained_path else []
        if cfg is not None and getattr(cfg, "output_dir", None):
            folders.append(Path(cfg.output_dir) / "checkpoints" / "last" / "pretrained_model")
        results = list({p.resolve(): p for f in folders for p in find_results(f)}.values())  # one folder may be both
    repo_id = repo_id or c.repo_id or "<repo_id>"
    dataset_repo_id = dataset_repo_id or (cfg.dataset.repo_id if cfg is not None else None)
    card_data = ModelCardData(license=license or "apache-2.0", library_name="lerobot", pipeline_tag="robotics",
                              tags=sorted(set(tags or []) | {"robotics", "lerobot", "particle", "lerobot-particle",
                                                             "diffusion"}),
                              model_name="particle", datasets=[dataset_repo_id] if dataset_repo_id else None)
    action = (c.output_features or {}).get("action")
    template = files("lerobot_particle.policy").joinpath("model_card_template.md").read_text(encoding="utf-8")
    return ModelCard.from_template(
        card_data, template_str=template, repo_url=REPOSITORY_URL, install=INSTALL, repo_id=repo_id,
        num_candidates=c.num_candidates, moving=c.moving_object, target=c.target_object, labels=list(c.action_labels),
        inputs=_input_rows(policy), action_representation=c.action_representation,
        train_action_shape=f"{tuple(action.shape)} float32" if action is not None else f"({c.horizon}, {c.n_particles}, 3)",
        model_rows=_model_rows(policy), training_rows=_training_rows(cfg, dataset_repo_id),
        results=results_markdown(results))


#: The checkpoint files a push uploads (never the validation or evaluation folders beside them).
CHECKPOINT_FILES = ("config.json", "model.safetensors", "train_config.json", "policy_preprocessor.json",
                    "policy_postprocessor.json")
