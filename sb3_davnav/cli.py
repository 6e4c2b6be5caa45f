"""The ``sb3-davnav`` command line (also ``python -m sb3_davnav``).

Subcommands: ``scenes`` (list families and splits, draw a scene), ``bench`` (speed
figures), ``train``, ``evaluate``, ``record`` and ``quickstart`` (the README's main job).
A user error (bad argument, missing file, wrong model kind) prints one line and exits 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

__all__ = ["main", "UsageError"]


class UsageError(Exception):
    """A problem with what the user asked for: reported in one line, exit code 2."""


def _cmd_scenes(args: argparse.Namespace) -> int:
    from sb3_davnav.datasets.embedded import FAMILIES, load_scene

    if args.show is None:
        for name, fam in FAMILIES.items():
            splits = ", ".join(f"{s} {n}" for s, n in fam.splits.items())
            print(
                f"{name:13s} stands in for {fam.stands_in_for}; grid {fam.grid_size} m, "
                f"audio {fam.sample_rate} Hz, {fam.params.min_area:g}-{fam.params.max_area:g} m^2; "
                f"scenes: {splits}"
            )
        return 0
    parts = args.show.split("/")
    if len(parts) != 3:
        raise UsageError(f"--show takes FAMILY/SPLIT/INDEX (e.g. replica_like/train/0), got {args.show!r}")
    family, split, index = parts
    try:
        scene = load_scene(family, split, int(index))
    except ValueError as err:
        raise UsageError(str(err)) from None
    from sb3_davnav.world.topdown import render_topdown, save_png

    image = render_topdown(scene.plan, nodes_xy=scene.positions)
    out = Path(args.output or f"{family}-{split}-{int(index):03d}.png")
    save_png(image, out)
    print(f"{scene!r}: {len(scene.plan.rooms)} rooms, {len(scene.plan.doorways)} doorways, "
          f"{len(scene.plan.furniture)} pieces of furniture -> {out}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    import importlib

    names = ["depth", "audio", "env", "train"] if args.what == "all" else [args.what]
    for name in names:
        module = importlib.import_module(f"sb3_davnav.benchmarks.{name}")
        module.main(quick=args.quick)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sb3-davnav",
        description="Audio-visual navigation toward static and moving sound sources (SB3).",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("scenes", help="list scene families and splits, or draw one scene as a PNG")
    p.add_argument("--show", metavar="FAMILY/SPLIT/INDEX", help="draw this scene top-down")
    p.add_argument("--output", "-o", help="PNG path (default FAMILY-SPLIT-INDEX.png)")
    p.set_defaults(func=_cmd_scenes)

    p = sub.add_parser("bench", help="print speed figures (depth, audio, env, train)")
    p.add_argument("what", nargs="?", default="all", choices=["all", "depth", "audio", "env", "train"])
    p.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run)")
    p.set_defaults(func=_cmd_bench)

    try:
        from sb3_davnav import workflow
    except ImportError:  # the training workflow is optional until its module exists
        workflow = None  # type: ignore[assignment]
    if workflow is not None:
        workflow.add_subcommands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UsageError as err:
        print(f"sb3-davnav {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"sb3-davnav {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
