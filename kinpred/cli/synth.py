"""``kinpred synth --out DIR --preset {tiny,demo,full} [--seed N] [--coupling C] [--calibrate] [--probe]``:
write a synthetic dataset, optionally measure it against the paper (baselines) and for partner information."""

from __future__ import annotations

from pathlib import Path

from kinpred.choices import DEFAULT_COUPLING, PRESETS


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "synth", help="write a synthetic two-person assistance dataset in the HHI-Assist format")
    parser.add_argument("--out", type=Path, required=True, help="output folder (pair folders + manifest.csv)")
    parser.add_argument("--preset", choices=PRESETS, default="demo",
                        help="tiny: 7 takes for tests; demo: ~75 takes; full: Table I counts (908 takes)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (same seed, same files)")
    parser.add_argument("--coupling", type=float, default=DEFAULT_COUPLING,
                        help="how strongly and promptly each agent responds to the partner (>= 0; 0: the "
                             "partner's past tells nothing beyond the agent's own; default %(default)g)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--calibrate", action="store_true",
                        help="then print Zero-Vel / Const-Vel MPJPE on the test split against the paper's Table III")
    parser.add_argument("--probe", action="store_true",
                        help="then print the linear probe's partner information (own vs own + partner's past, "
                             "the partner seen 0.5 s longer, and the partner's future as an oracle ceiling)")
    parser.set_defaults(func=run)


def run(args) -> int:
    from kinpred.data.synth import generate_dataset

    takes = generate_dataset(args.out, args.preset, seed=args.seed, progress=not args.quiet, coupling=args.coupling)
    pairs = len({take.pair for take in takes})
    print(f"wrote {len(takes)} takes ({2 * len(takes)} BVH files) of {pairs} pairs and manifest.csv to {args.out} "
          f"(synthetic data, not HHI-Assist recordings; coupling {args.coupling:g})")
    if args.calibrate:
        from kinpred.data.synth.calibration import baseline_mpjpe, calibration_checks

        figures = baseline_mpjpe(args.out, "test", progress=not args.quiet)
        for name, agents in figures.items():
            for agent, values in agents.items():
                print(f"synthetic test split, {name} {agent}: " + ", ".join(f"{k} {v:.1f}" for k, v in values.items()))
        for description, passed in calibration_checks(figures):
            print(f"{'ok  ' if passed else 'MISS'} {description}")
    if args.probe:
        from kinpred.data.synth.probe import gains, partner_information

        errors = partner_information(args.out)
        for agent, gain in gains(errors).items():
            e = errors[agent]
            print(f"linear probe ({args.preset}, coupling {args.coupling:g}), train -> test, {agent} MPJPE avg: "
                  f"own past {e['own']:.1f} mm, + partner's past {e['own+partner']:.1f} mm "
                  f"(gain {gain['partner']:+.1%}), partner seen 0.5 s longer {e['own+delayed partner']:.1f} mm "
                  f"(further gain {gain['delayed']:+.1%}); the partner's whole future, an oracle (the most a linear "
                  f"map of its joints gives) {e['own+partner future']:.1f} mm (gain {gain['oracle']:+.1%})")
    return 0
