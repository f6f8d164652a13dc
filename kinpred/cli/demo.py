"""``kinpred demo [--out runs/demo]``: the embedded main job that ``make demo`` runs (kinpred.evaluation.demo):
generate data, train CPU-scale models, evaluate them against the baselines, export a prediction, write the
report, and print where it is."""

from __future__ import annotations

from pathlib import Path

from kinpred.cli.options import add_device_option, add_threads_option


def register(subparsers) -> None:
    parser = subparsers.add_parser("demo", help="generate data, train, evaluate, export and report (make demo)")
    parser.add_argument("--out", type=Path, default=Path("runs/demo"), help="output folder (default runs/demo)")
    parser.add_argument("--preset", default="demo", help="generator preset: tiny, demo or full (default demo)")
    parser.add_argument("--epochs", type=int, default=None,
                        help="every learned model's epochs (default: the demo plan's budgets)")
    parser.add_argument("--max-train-windows", type=int, default=None,
                        help="override the CPU configs' training windows")
    parser.add_argument("--max-eval-windows", type=int, default=None,
                        help="override the demo plan's random evaluation subset")
    parser.add_argument("--steps", type=int, default=None, help="sampler steps (default: each run's own)")
    add_device_option(parser)
    add_threads_option(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    from kinpred.devices import resolve_device, set_torch_threads
    from kinpred.evaluation.demo import DemoSettings, run_demo

    set_torch_threads(args.threads)
    settings = DemoSettings(preset=args.preset, epochs=args.epochs, max_train_windows=args.max_train_windows,
                            max_eval_windows=args.max_eval_windows, steps=args.steps,
                            device=str(resolve_device(args.device)))
    outcome = run_demo(args.out, settings)
    for finding in outcome.findings:
        print(f"  {'yes' if finding.holds else 'NO '}  {finding.statement}")
    print(f"demo finished in {outcome.elapsed_s:.0f} s; report: {outcome.report}")
    return 0
