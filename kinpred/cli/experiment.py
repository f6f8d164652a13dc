"""``kinpred experiment --plan PLAN.toml --data DIR --out DIR``: train (or reuse) and evaluate a matrix of
runs, then write ``results.json``, the plots and ``report.md`` (plan format: kinpred.evaluation.experiment). A plan
with a ``[sweep]`` table generates its own data at each coupling (kinpred.evaluation.sweep); --data is unused."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from kinpred.cli.options import add_device_option, add_threads_option


def register(subparsers) -> None:
    parser = subparsers.add_parser("experiment", help="train/evaluate a plan of runs and write the report")
    parser.add_argument("--plan", type=Path, required=True, help="plan file, e.g. configs/experiments/cpu.toml")
    parser.add_argument("--data", type=Path, help="an indexed dataset directory (any dataset); not for a [sweep] plan")
    parser.add_argument("--out", type=Path, required=True,
                        help="output directory: runs/, results.json, plots/, report.md")
    parser.add_argument("--training-seeds", type=int, nargs="+", metavar="SEED",
                        help="train every run once per seed and report their mean (beats the plan's training_seeds)")
    parser.add_argument("--jobs", type=int, default=1,
                        help="train this many runs at a time, each in its own process on one CPU thread (default 1)")
    add_device_option(parser)
    add_threads_option(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    from kinpred.devices import resolve_device, set_torch_threads
    from kinpred.errors import KinpredError
    from kinpred.evaluation.experiment import checked_training_seeds, load_plan, run_experiment

    set_torch_threads(args.threads)
    device = str(resolve_device(args.device))
    plan = load_plan(args.plan)
    if args.jobs < 1:
        raise KinpredError(f"--jobs must be at least 1, got {args.jobs}")
    if args.training_seeds is not None:
        plan = replace(plan, training_seeds=checked_training_seeds(args.training_seeds, where="--training-seeds"))
    if plan.sweep:
        from kinpred.evaluation.sweep import run_sweep

        run_sweep(plan, args.out, device=device, jobs=args.jobs)
        print(f"report: {args.out / 'report.md'}")
        return 0
    if args.data is None:
        raise KinpredError("--data is required for a plan without [sweep]", path=args.plan)
    report = run_experiment(plan, args.data, args.out, device=device, jobs=args.jobs)
    print(f"report: {report}")
    return 0
