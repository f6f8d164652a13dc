"""``kinpred synth --out DIR --preset {tiny,demo,full} [--seed N]``: write a synthetic dataset."""

from __future__ import annotations

from pathlib import Path


def register(subparsers) -> None:
    from kinpred.data.synth import PRESETS

    parser = subparsers.add_parser(
        "synth", help="write a synthetic two-person assistance dataset in the HHI-Assist format")
    parser.add_argument("--out", type=Path, required=True, help="output folder (pair folders + manifest.csv)")
    parser.add_argument("--preset", choices=PRESETS, default="demo",
                        help="tiny: 7 takes for tests; demo: ~75 takes; full: Table I counts (908 takes)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (same seed, same files)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args) -> int:
    from kinpred.data.synth import generate_dataset

    takes = generate_dataset(args.out, args.preset, seed=args.seed, progress=not args.quiet)
    pairs = len({take.pair for take in takes})
    print(f"wrote {len(takes)} takes ({2 * len(takes)} BVH files) of {pairs} pairs and manifest.csv to {args.out} "
          "(synthetic data, not HHI-Assist recordings)")
    return 0
