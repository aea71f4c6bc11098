"""How closely K knots in time hold the demonstrations' rigid motions (``--policy.sample_knots``).

    python benchmarks/sample_knots_fit.py --dataset runs/main/prepared --knots 8 12 16 20 24 28 \
        --output docs/results/archive/main_job_current/sample_knots_fit.json

For every prepared sample (training and validation): its rigid motion (centroid displacement
and Kabsch rotation from frame 0, as the rigid model's training target), the least-squares knots,
and the motion rebuilt from them. Reported per K: the centroid error (m) and rotation error (deg)
of the rebuilt frames (mean, 99th percentile, max), and the change of the centroid path length
(m), against the frame-by-frame sample (K = T).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch


def knot_fit(tracks: np.ndarray, knots: int) -> dict:
    """Fit errors of ``knots`` knots over tracks (S, T, N, 3), metres / degrees."""
    from lerobot_particle.policy import rigid_motion, time_knots

    track = torch.as_tensor(tracks, dtype=torch.float64)
    unit = torch.ones(3, dtype=torch.float64)
    motion = rigid_motion.motion_from_track(track, unit)  # (S, 9, 1, T)
    rebuilt = time_knots.from_knots(time_knots.to_knots(motion, knots), track.shape[1])
    d, d_fit = motion[:, :3, 0], rebuilt[:, :3, 0]  # (S, 3, T)
    centroid_err = (d - d_fit).norm(dim=1).numpy()
    R = rigid_motion.rotation_from_6d(motion[:, 3:, 0].transpose(1, 2))
    R_fit = rigid_motion.rotation_from_6d(rebuilt[:, 3:, 0].transpose(1, 2))
    cos = (((R_fit.transpose(-1, -2) @ R).diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1)
    rot_err = np.degrees(torch.arccos(cos).numpy())
    length = d.diff(dim=-1).norm(dim=1).sum(-1)
    length_fit = d_fit.diff(dim=-1).norm(dim=1).sum(-1)

    def stats(x):
        return {"mean": float(np.mean(x)), "p99": float(np.percentile(x, 99)), "max": float(np.max(x))}

    return {"knots": knots, "centroid_error_m": stats(centroid_err), "rotation_error_deg": stats(rot_err),
            "path_length_change_m": stats(np.abs((length_fit - length).numpy()))}


def main(argv=None) -> int:
    from lerobot_particle.policy.validation import load_prepared_episodes
    from lerobot_particle.provenance import provenance

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True, help="a prepared particle dataset (lerobot-particle prepare)")
    ap.add_argument("--knots", type=int, nargs="+", default=[8, 12, 16, 20, 24, 28])
    ap.add_argument("--output", default=None, help="write the JSON here (default: print only)")
    args = ap.parse_args(argv)
    episodes = load_prepared_episodes(args.dataset)
    rows = [knot_fit(episodes.tracks, k) for k in args.knots]
    report = {"dataset": args.dataset, "samples": int(len(episodes.tracks)), "T": int(episodes.tracks.shape[1]),
              "fits": rows, "meta": provenance(0)}
    for r in rows:
        print(f"K={r['knots']:3d}  centroid error mean {r['centroid_error_m']['mean'] * 1000:.2f} mm, max "
              f"{r['centroid_error_m']['max'] * 1000:.2f} mm; rotation error mean {r['rotation_error_deg']['mean']:.2f} deg, "
              f"max {r['rotation_error_deg']['max']:.2f} deg; path length change max "
              f"{r['path_length_change_m']['max'] * 1000:.1f} mm")
    if args.output:
        Path(args.output).write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
