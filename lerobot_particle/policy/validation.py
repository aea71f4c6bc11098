"""Validation of a trained particle policy on a prepared dataset (thesis 5.1, Tables 5.1 / 5.2).

For each held-out sample the policy generates M candidates from the sample's frame-0 clouds
and action label; the metrics of :func:`lerobot_particle.geometry.trajectory_metrics` are
computed for

- ``single``: one sample, no optimisation (Table 5.1; candidate 0 of the batch);
- ``selected``: the Mahalanobis choice among the M candidates (Table 5.2, eq. 4.10);
- ``selected_corrected``: the same, after the rotation correction of 4.4 (what the
  planner hands the robot);
- ``nearest_demonstration``: not the policy but a reference: the training demonstration of the
  same action whose first clouds are nearest, its rigid motion applied to the held-out first
  cloud. It scores what a perfect sampler of the demonstrations would score (another draw of
  the demonstrator at nearly the same placement): the floor of the distance metrics.

Distances in metres, angles in degrees, as the thesis reports them.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from .. import geometry as g
from ..planning import plan_from_candidates
from .amount import REQUEST_KEY
from .card import metrics_table
from .checkpoint import load_particle_policy
from .errors import ParticlePolicyError
from .modeling_particle import request_conditioned, stats_at_request
from .prepared_episodes import PreparedEpisodes, load_prepared_episodes
from .reference import nearest_order, replay

VARIANTS = ("single", "selected", "selected_corrected", "nearest_demonstration")


def nearest_demonstration(episodes: PreparedEpisodes, index: int, reference_indices) -> tuple[int, np.ndarray]:
    """The reference sample of ``index``'s action whose first clouds (moving and target, cup frame)
    are nearest (mean point distance, grid order), and its rigid motion (centroid displacement and
    Kabsch rotation from its frame 0) applied to ``index``'s first cloud: (its index, track (T, N, 3))."""
    label = episodes.tasks[index]
    pool = [j for j in reference_indices if episodes.tasks[j] == label and j != index]
    if not pool:
        raise ParticlePolicyError(f"no reference demonstration of {label!r} to compare sample {index} with")
    j = pool[int(nearest_order(episodes.tracks[pool, 0], episodes.targets[pool], episodes.tracks[index, 0],
                               episodes.targets[index])[0])]
    track = replay(torch.as_tensor(episodes.tracks[j])[None], torch.as_tensor(episodes.tracks[index, 0]))[0].numpy()
    return j, track


def evaluate_policy(policy, episodes: PreparedEpisodes, indices, *, num_candidates: int = 20, seed: int = 0,
                    batch_scenes: int = 8, reference_indices=None) -> dict:
    """Metrics per sample and their means per variant (``single`` / ``selected`` / …).

    Returns ``{"per_sample": [...], "mean": {variant: {metric: value}}, "by_action": ...}``;
    with ``num_candidates == 1`` only ``single`` is computed. ``reference_indices`` (the
    training samples) add the ``nearest_demonstration`` reference.
    """
    policy.eval()
    gen = torch.Generator(device="cpu").manual_seed(seed)
    indices = list(indices)
    if not indices:
        raise ParticlePolicyError("no validation samples to evaluate")
    results = []
    for start in range(0, len(indices), batch_scenes):
        chunk = indices[start:start + batch_scenes]
        moving0 = torch.as_tensor(episodes.tracks[chunk, 0], dtype=torch.float32)
        target = torch.as_tensor(episodes.targets[chunk], dtype=torch.float32)
        tasks = [episodes.tasks[i] for i in chunk]
        asked = None  # a model conditioned on the request is asked what each demonstration was asked
        if request_conditioned(policy.config):
            if episodes.requests is None:
                raise ParticlePolicyError(f"the policy is conditioned on the request ({REQUEST_KEY}); the dataset has none")
            asked = torch.as_tensor(episodes.requests[chunk, :2], dtype=torch.float32)
        cands = policy.generate_tracks(moving0, target, tasks, num_candidates, generator=gen,
                                       request=asked).cpu().double().numpy()
        for j, i in enumerate(chunk):
            truth, cup, label = episodes.tracks[i], episodes.targets[i], tasks[j]
            stats = policy.feature_stats(label)
            row = {"index": int(i), "action": label, "tracks": {"single": cands[j, 0]},
                   # the floor for D²: the held-out demonstration itself against the training statistics
                   "demonstration_mahalanobis_sq": float(g.mahalanobis_sq(g.trajectory_features(truth, cup)[None],
                                                                          stats.mean, stats.cov)[0]),
                   # how the demonstration itself turns per step: the floor for the step rotations
                   "demonstration_peak_step_rotation_deg": float(g.step_rotations_deg(truth).max())}
            if num_candidates > 1:
                # selection as the policy plans (at the demonstration's request where it is conditioned on one;
                # over all distances, or at this scene's, thesis 5.6); the metrics below always score against
                # the action's whole distribution
                chosen = stats_at_request(policy.feature_stats, None if asked is None else asked[j:j + 1])(label)
                if policy.config.selection_distance_conditioned:
                    chosen = chosen.at_initial_distance(g.initial_distance(truth[0], cup))
                sel = plan_from_candidates(cands[j], cup, chosen, select=True, correct=False)
                cor = plan_from_candidates(cands[j], cup, chosen, select=True, correct=True,
                                           correction_fraction=policy.config.correction_fraction,
                                           correction_target=policy.config.correction_target)
                row["tracks"]["selected"] = sel.track
                row["tracks"]["selected_corrected"] = cor.track
                row["selected_index"] = sel.index
            if reference_indices is not None:
                row["nearest_demonstration_index"], row["tracks"]["nearest_demonstration"] = \
                    nearest_demonstration(episodes, i, reference_indices)
            row["metrics"] = {v: g.trajectory_metrics(t, truth, cup, stats) for v, t in row["tracks"].items()}
            results.append(row)
    return summarize(results)


def _mean(rows: list[dict], variant: str) -> dict:
    keys = g.METRIC_NAMES
    vals = [r["metrics"][variant] for r in rows if variant in r["metrics"]]
    return {k: float(np.mean([v[k] for v in vals])) for k in keys} if vals else {}


def summarize(results: list[dict]) -> dict:
    variants = [v for v in VARIANTS if any(v in r["metrics"] for r in results)]
    by_action = {}
    for a in sorted({r["action"] for r in results}):
        rows = [r for r in results if r["action"] == a]
        by_action[a] = {"count": len(rows), "mean": {v: _mean(rows, v) for v in variants}, **_floors(rows)}
    return {"count": len(results), "variants": variants, "mean": {v: _mean(results, v) for v in variants},
            **_floors(results), "by_action": by_action, "per_sample": results}


#: what the held-out demonstrations themselves score: the floors beside the generated samples' means
FLOORS = ("demonstration_mahalanobis_sq", "demonstration_peak_step_rotation_deg")


def _floors(rows: list[dict]) -> dict[str, float]:
    out = {}
    for key in FLOORS:
        vals = [r[key] for r in rows if key in r]
        out[key] = float(np.mean(vals)) if vals else math.nan
    return out


def trajectory_figure(pred, truth, cup, title: str = ""):
    """Figure 5.1 analogue: generated (left) and ground-truth (right) particle trajectories in 3D.

    Particles are coloured by time step (colour bar), the black line is the moving cloud's
    centroid path and the red points the target cloud (legend). Returns the figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D

    fig = plt.figure(figsize=(11, 4.8))
    lims = np.concatenate([pred.reshape(-1, 3), truth.reshape(-1, 3), cup])
    lo, hi = lims.min(axis=0), lims.max(axis=0)
    axes = []
    for k, (name, trk) in enumerate((("generated", pred), ("ground truth", truth))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        T = trk.shape[0]
        colours = plt.cm.viridis(np.linspace(0, 1, T))
        for t in range(0, T, max(1, T // 20)):
            ax.scatter(*trk[t].T, s=3, color=colours[t])
        ax.plot(*trk.mean(axis=1).T, color="k", lw=1)
        ax.scatter(*cup.T, s=4, color="tab:red")
        ax.set_xlim(lo[0], hi[0]); ax.set_ylim(lo[1], hi[1]); ax.set_zlim(lo[2], hi[2])  # noqa: E702
        ax.set_xlabel("x (m)"); ax.set_ylabel("y (m)"); ax.set_zlabel("z (m)")  # noqa: E702
        ax.set_title(name)
        axes.append(ax)
    T = pred.shape[0]
    bar = fig.colorbar(plt.cm.ScalarMappable(norm=Normalize(0, T - 1), cmap="viridis"), ax=axes, shrink=0.7, pad=0.08)
    bar.set_label("time step t of the moving object's particles")
    fig.legend(handles=[Line2D([], [], color="k", lw=1, label="centroid path of the moving object"),
                        Line2D([], [], color="tab:red", marker="o", ls="", ms=4, label="target cloud (cup frame, t = 0)")],
               loc="lower center", ncol=2, frameon=False)
    if title:
        fig.suptitle(title)
    return fig


def plot_generated_vs_truth(pred, truth, cup, path, title: str = "") -> Path:
    """:func:`trajectory_figure` saved as a PNG at ``path``."""
    import matplotlib.pyplot as plt

    fig = trajectory_figure(pred, truth, cup, title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def json_ready(summary: dict) -> dict:
    """The summary without the track arrays (for JSON)."""
    out = {k: v for k, v in summary.items() if k != "per_sample"}
    out["per_sample"] = [{k: v for k, v in r.items() if k != "tracks"} for r in summary["per_sample"]]
    return out


def run_validation(policy_path, dataset_root, *, output=None, num_candidates: int = 20, split: str = "validation",
                   seed: int = 0, n_plots: int = 3, actions: str = "all", config=None,
                   policy_overrides: dict | None = None) -> dict:
    """``lerobot-particle validate``: metrics on a split, JSON + markdown + PNG plots in ``output``;
    ``config``: the checkpoint's config with ``policy_overrides`` already applied (recorded)."""
    import json

    policy = load_particle_policy(policy_path, config=config)
    episodes = load_prepared_episodes(dataset_root)
    if (policy.config.n_particles, policy.config.horizon) != (episodes.meta.N, episodes.meta.T):
        raise ParticlePolicyError(f"{dataset_root}: N={episodes.meta.N}, T={episodes.meta.T} but the policy was trained "
                                  f"for N={policy.config.n_particles}, T={policy.config.horizon}")
    indices = [i for i in episodes.split(split) if actions == "all" or episodes.tasks[i] in actions.split(",")]
    train = episodes.split("train") if "train" in episodes.meta.splits else []
    reference = [i for i in train if i not in set(indices)]
    summary = evaluate_policy(policy, episodes, indices, num_candidates=num_candidates, seed=seed,
                              reference_indices=reference or None)
    output = Path(output) if output is not None else Path(policy_path) / "validation"
    output.mkdir(parents=True, exist_ok=True)
    plots = []
    for r in summary["per_sample"][:n_plots]:
        variant = "selected_corrected" if "selected_corrected" in r["tracks"] else "single"
        i = r["index"]
        plots.append(str(plot_generated_vs_truth(r["tracks"][variant], episodes.tracks[i], episodes.targets[i],
                                                 output / f"sample_{i:03d}_{r['action']}.png",
                                                 title=f"sample {i} ({r['action']}, {variant})")))
    from ..provenance import provenance

    report = json_ready(summary)
    meta = provenance(seed)
    report.update({"policy": str(policy_path), "policy_overrides": dict(policy_overrides or {}),
                   "dataset": str(dataset_root), "split": split,
                   "num_candidates": num_candidates, "seed": seed, "plots": plots, "meta": meta})
    (output / "validation.json").write_text(json.dumps(report, indent=2, default=float))
    text = metrics_table(summary, f"Validation on {len(indices)} samples of {dataset_root} ({split} split), "
                                  f"M = {num_candidates}, seed {seed}; {meta['machine']}, commit {meta['commit']}, "
                                  f"{meta['utc']} UTC")
    (output / "validation.md").write_text(text + "\n")
    report["table"] = text
    report["output"] = str(output)
    return report
