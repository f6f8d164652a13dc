"""``kinpred evaluate``: MPJPE and link-length figures of a run or a baseline on a split, as JSON.

The JSON schema is the README's ("Evaluation"); the text printed is a summary of it.
"""

from __future__ import annotations

import json
from pathlib import Path

from kinpred.choices import ABLATIONS, AGGREGATES, BASELINES, EVALUATION_SPLITS, SAMPLER_NAMES
from kinpred.cli.options import add_device_option, add_threads_option


def register(subparsers) -> None:
    parser = subparsers.add_parser("evaluate", help="evaluate a run or a baseline (MPJPE, link lengths) to JSON")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--run", type=Path, help="a run directory (kinpred train --out)")
    source.add_argument("--baseline", choices=BASELINES, help="a parameter-free baseline")
    parser.add_argument("--data", type=Path, required=True, help="an indexed dataset directory")
    parser.add_argument("--split", choices=tuple(EVALUATION_SPLITS), default="test",
                        help="test, val, or (HHI-Assist) generalization (task 3) (default test)")
    parser.add_argument("--samples", type=int, default=1, help="predictions per window (default 1)")
    parser.add_argument("--aggregate", choices=AGGREGATES, default="mean",
                        help="combine the samples: mean, median, or best (an oracle: best of N vs ground truth)")
    parser.add_argument("--sampler", choices=SAMPLER_NAMES, default=None, help="diffusion sampler (default: the run's)")
    parser.add_argument("--steps", type=int, default=None, help="sampler steps (default: the run's)")
    parser.add_argument("--ablate", choices=ABLATIONS, default=None,
                        help="network: the learned network's contribution zeroed (what is left: any linear or skip "
                             "path; a model without one predicts the held last observed pose); partner: every "
                             "partner a stranger from another window, standing where the recorded one stood")
    parser.add_argument("--delayed", action="store_true", help="observe the partner 0.5 s longer (delayed coupling)")
    parser.add_argument("--max-windows", type=int, default=None, help="evaluate a random subset of this many windows")
    parser.add_argument("--batch-size", type=int, default=256, help="windows per batch (default 256)")
    parser.add_argument("--seed", type=int, default=0, help="sampling noise and the random subset (default 0)")
    add_device_option(parser)
    add_threads_option(parser)
    parser.add_argument("--out", type=Path, required=True, help="the JSON file to write")
    parser.set_defaults(func=run)


def run(args) -> int:
    from kinpred.data import load_windows
    from kinpred.devices import resolve_device, set_torch_threads
    from kinpred.errors import KinpredError
    from kinpred.evaluation.evaluate import evaluate
    from kinpred.evaluation.experiment import evaluation_indices
    from kinpred.evaluation.report import format_row
    from kinpred.training import baseline_run, load_run

    if args.samples < 1 or (args.steps is not None and args.steps < 1) or args.batch_size < 1:
        raise KinpredError("--samples, --steps and --batch-size must be at least 1")
    set_torch_threads(args.threads)
    device = resolve_device(args.device)
    if args.run is not None:
        run_ = load_run(args.run, device=device)
        windows = load_windows(args.data, EVALUATION_SPLITS[args.split], run_.protocol)
    else:
        from kinpred.data.protocol import Protocol

        windows = load_windows(args.data, EVALUATION_SPLITS[args.split], Protocol())
        run_ = baseline_run(args.baseline, windows.protocol, windows.skeleton_parents, device, windows.roles)
    if tuple(run_.roles) != tuple(windows.roles):
        raise KinpredError(f"run {run_.name} predicts the agents {', '.join(run_.roles)}; the dataset has "
                           f"{', '.join(windows.roles)}", path=args.data)
    indices = evaluation_indices(len(windows), args.max_windows, args.seed)
    row = evaluate(run_, windows, samples=args.samples, aggregate=args.aggregate, steps=args.steps,
                   delayed=args.delayed, batch_size=args.batch_size, split=args.split, indices=indices,
                   seed=args.seed, ablate=args.ablate, sampler=args.sampler)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(row, indent=1) + "\n")
    print(format_row(row))
    print(f"wrote {args.out}")
    return 0
