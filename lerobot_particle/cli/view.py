"""``lerobot-particle view``: raw or prepared datasets, or a plan, in 3D over time (rerun, PNG, MP4)."""

from __future__ import annotations

import argparse
from pathlib import Path


def _view(args) -> int:
    from .. import viewer

    if args.what == "raw":
        scene = viewer.scene_from_raw(args.root, args.index)
    elif args.what == "prepared":
        scene = viewer.scene_from_prepared(args.root, args.index)
    else:
        if not args.policy_path:
            raise viewer.ViewerError("view plan: pass --policy.path=<checkpoint>/pretrained_model")
        from ..policy.checkpoint import load_particle_policy

        policy = load_particle_policy(args.policy_path)
        scene = viewer.scene_from_plan(policy, args.root, args.index, num_candidates=args.candidates, seed=args.seed)
    out = Path(args.output) if args.output else Path(f"view_{args.what}_{args.index}.rrd")
    written = []
    if not args.no_rrd:
        written.append(viewer.write_rrd(scene, out.with_suffix(".rrd"), spawn=args.spawn))
    if args.png:
        written.append(viewer.render_png(scene, out.with_suffix(".png")))
    if args.mp4:
        written.append(viewer.render_mp4(scene, out.with_suffix(".mp4"), fps=args.fps))
    for path in written:
        print(f"wrote {path}")
    if not written:
        raise viewer.ViewerError("view: nothing to write; drop --no-rrd or add --png / --mp4")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("view", help="show a raw or prepared dataset, or a plan, in 3D over time (rerun .rrd, PNG, MP4)")
    p.add_argument("what", choices=["raw", "prepared", "plan"], help="raw dataset episode, prepared sample, or a plan for one")
    p.add_argument("--root", required=True, help="the dataset folder (for plan: a prepared dataset)")
    p.add_argument("--index", type=int, default=0, help="episode (raw) or sample (prepared, plan) index")
    p.add_argument("--policy.path", dest="policy_path", default=None, help="checkpoint folder for 'plan'")
    p.add_argument("--candidates", type=int, default=None, help="M for 'plan' (default: the policy's)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--output", default=None, help="output path without suffix (default: view_<what>_<index>)")
    p.add_argument("--png", action="store_true", help="also write a PNG of key frames")
    p.add_argument("--mp4", action="store_true", help="also write an MP4 of every frame")
    p.add_argument("--fps", type=int, default=10)
    p.add_argument("--no-rrd", action="store_true", help="skip the rerun recording")
    p.add_argument("--spawn", action="store_true", help="open the rerun viewer while writing")
    p.set_defaults(func=_view)
