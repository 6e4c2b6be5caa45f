"""The command line of the learning benchmark: ``sb3-davnav bench learning``'s options and
what it does with them."""

from __future__ import annotations

import argparse

from sb3_davnav.benchmarks.learning.plan import DEFAULT_PLAN, DEFAULT_SUMMARIES, default_paths, load_plan
from sb3_davnav.benchmarks.learning.report import write_report
from sb3_davnav.benchmarks.learning.runner import job_line, plan_jobs, run_plan
from sb3_davnav.common.files import check_writable
from sb3_davnav.common.validation import check_int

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
                        help="write the report from the kept summaries (no run, no run folder needed); the "
                             "summaries of several machines copied into one folder merge here")
    parser.add_argument("--list", action="store_true",
                        help="print the (run, seed)s to do, one a line as the options that do it (a job "
                             "array's lines), and stop")
    parser.add_argument("--no-baselines", action="store_true",
                        help="do not evaluate the baselines of the runs' tables (another job does)")
    parser.add_argument("--trust-model-file", action="store_true",
                        help="admit a policy or features extractor of one's own that a run names by dotted "
                             "path (it imports and runs that code: only code you trust)")
    parser.add_argument("--ray", nargs="?", const="", metavar="ADDRESS",
                        help="run each (run, seed) as a task of a Ray cluster: ADDRESS (host:port, or auto: "
                             "the running one), or without it a local Ray (pip install 'sb3-davnav[cluster]')")
    parser.add_argument("--task-cpus", type=int, default=1, metavar="N",
                        help="CPUs each Ray task asks for, and its torch threads (default 1)")
    parser.add_argument("--threads", type=int, metavar="N",
                        help="torch threads of each (run, seed) (default: the cores its env workers leave; "
                             "under --ray: --task-cpus)")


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
    # Where the report and the runs go can be written: refused now in one line, not after the runs.
    check_writable(output, "--output")
    if not args.report_only and not getattr(args, "list", False):
        check_writable(args.log_root, "--log-root", folder=True)
        check_writable(summaries, "--summaries", folder=True)
    if getattr(args, "list", False):
        for name, seed in plan_jobs(plan, args.runs, args.seeds):
            print(job_line(plan, name, seed))
        return
    if not args.report_only:
        check_int("--task-cpus", args.task_cpus, 1)
        run_plan(plan, args.runs, args.log_root, summaries=summaries, seeds=args.seeds,
                 trust=args.trust_model_file, baselines=not args.no_baselines, threads=args.threads,
                 ray=args.ray, task_cpus=args.task_cpus)
    path = write_report(plan, summaries, output)
    print(f"report: {path}")
