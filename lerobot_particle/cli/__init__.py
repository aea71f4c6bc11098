"""``lerobot-particle``: the project's command line, one module per group of subcommands."""

from __future__ import annotations

import argparse
import os
import sys
import warnings

from ..errors import TRACEBACK_ENV, is_user_error, one_line
from . import baseline, data, demo, evaluation, experiments, policy, view

GROUPS = (demo, data, policy, evaluation, experiments, baseline, view)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lerobot-particle", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    for group in GROUPS:
        group.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand. The error contract (docs/errors.md): argparse's own usage errors and
    ``--help`` behave as argparse does (exit 2 / 0); a :class:`~lerobot_particle.errors.ParticleError`
    or gym_pour's ``PourEnvError`` becomes one line on stderr and exit status 2; any other
    exception is a bug and keeps its traceback."""
    from ..quiet import quiet_torchcodec_fallback

    args = build_parser().parse_args(argv)
    # `datasets` draws a "Map" progress bar for every dataset it opens: not our output (read at its import);
    # LeRobot re-enables them after each metadata write, and `datasets` warns that the variable wins
    os.environ.setdefault("HF_DATASETS_DISABLE_PROGRESS_BARS", "1")
    warnings.filterwarnings("ignore", message="Cannot enable progress bars", category=UserWarning)
    quiet_torchcodec_fallback()  # LeRobot's ~200-line notice that FFmpeg is missing is not our output
    try:
        return args.func(args)
    except Exception as exc:
        if not is_user_error(exc) or os.environ.get(TRACEBACK_ENV, "") not in ("", "0"):
            raise
        print(f"lerobot-particle {args.command}: error: {one_line(exc, 2000)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
