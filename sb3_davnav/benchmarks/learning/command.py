"""The command line of the learning benchmark: ``sb3-davnav bench learning``'s options and
what it does with them."""

from __future__ import annotations

import argparse

from sb3_davnav.benchmarks.learning.plan import DEFAULT_PLAN, DEFAULT_SUMMARIES, default_paths, load_plan
from sb3_davnav.benchmarks.learning.report import write_report
from sb3_davnav.benchmarks.learning.runner import run_plan

__all__ = ["add_arguments", "main"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``sb3-davnav bench learning``."""
    parser.add_argument("--config", default=str(DEFAULT_PLAN), help="the plan (default: the packaged learning.yml)")
    parser.add_argument("--runs", nargs="+", metavar="RUN", help="runs of the plan to do (default: all)")
    parser.add_argument("--seeds", nargs="+", type=int, metavar="SEED",
                        help="only these seeds of each run (default: the plan's), e.g. one seed per core")
    parser.add_argument("--log-root", default="runs/learning", help="where the runs live (default runs/learning)")
    parser.add_argument("--output", help="the report (default docs/results.md; for a plan with split: val, "
                                         "PLAN.md beside the plan)")
    parser.add_argument("--summaries", "--keep-summaries", metavar="DIR",
                        help="where each finished run's small summary is copied and the report reads them "
                             f"(default {DEFAULT_SUMMARIES}, kept in the repository; for a plan with split: val, "
                             "PLAN-runs/ beside the plan)")
    parser.add_argument("--report-only", action="store_true",
                        help="write the report from the kept summaries (no run, no run folder needed)")


def main(args: argparse.Namespace | None = None, quick: bool = False) -> None:
    """Run the plan (or the runs asked for), then write the report."""
    if args is None:
        parser = argparse.ArgumentParser(description="The learning benchmark.")
        add_arguments(parser)
        args = parser.parse_args([])
    plan = load_plan(args.config)
    summaries, output = default_paths(plan)
    summaries = args.summaries or summaries
    output = args.output or output
    if not args.report_only:
        run_plan(plan, args.runs, args.log_root, summaries=summaries, seeds=args.seeds)
    path = write_report(plan, summaries, output)
    print(f"report: {path}")
