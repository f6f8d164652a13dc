"""``kinpred train --config C [--data DIR] [--out RUN] [--device auto|cpu|cuda|cuda:N] [--epochs N] [--resume]``.

Under ``torchrun --nproc_per_node N -m kinpred train ...`` every process trains a shard (DDP); rank 0 writes.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from kinpred.cli.options import add_device_option, add_threads_option
from kinpred.errors import KinpredError


def register(subparsers) -> None:
    parser = subparsers.add_parser("train", help="train a predictor from a TOML run config")
    parser.add_argument("--config", type=Path, required=True, help="run config (configs/*.toml)")
    parser.add_argument("--data", type=Path, default=Path("data/demo"),
                        help="dataset folder with manifest.csv (default data/demo)")
    parser.add_argument("--out", type=Path, help="run folder (default runs/<config name>)")
    add_device_option(parser)
    parser.add_argument("--epochs", type=int, help="override the config's train.epochs (with --resume: train "
                        "on to this many epochs)")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    add_threads_option(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.set_defaults(func=run)


def run(args) -> int:
    import torch

    from kinpred.devices import set_torch_threads
    from kinpred.training import load_config, train

    set_torch_threads(args.threads)
    config = load_config(args.config)
    out = args.out if args.out is not None else Path("runs") / config.name
    try:
        run_dir = train(config, args.data, out, device=args.device, epochs=args.epochs, resume=args.resume,
                        progress=not args.no_progress)
    finally:
        if torch.distributed.is_initialized():  # under torchrun
            torch.distributed.destroy_process_group()
    if int(os.environ.get("RANK", "0")) == 0:
        print(f"trained {config.name}: {run_dir}")
    return 0


def register_bench(bench) -> None:
    """``kinpred bench train`` and ``kinpred bench sample``."""
    parser = bench.add_parser("train", help="training windows/s of one or more configs (random windows, no "
                                            "dataset), timed in turn in one process")
    parser.add_argument("--config", type=Path, nargs="+", required=True,
                        help="one config, or several to compare: each round times every one in turn")
    add_device_option(parser)
    parser.add_argument("--batch-size", type=int, help="windows per update (default: each config's)")
    parser.add_argument("--updates", type=int, default=3, help="timed updates per config and round (default 3)")
    parser.add_argument("--rounds", type=int, default=1,
                        help="rounds over the configs (default 1); the median is over every round's updates")
    add_threads_option(parser)
    parser.add_argument("--json", action="store_true",
                        help="print JSON (key windows_per_s; with several configs a list, each with "
                             "ratio_to_first)")
    parser.set_defaults(func=run_bench_train)

    parser = bench.add_parser("sample", help="batch-1 latency of one prediction of every agent: the config's "
                                             "own sampling ([sample]: sampler, steps, samples, aggregate; key "
                                             "'configured'), DDPM-50, DDIM-10, DDIM-5")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--config", type=Path, help="time a freshly initialized model of this config")
    source.add_argument("--run", type=Path, help="time a trained run")
    parser.add_argument("--steps", type=int, help="time DDIM with this many steps only")
    parser.add_argument("--samples", type=int, help="samples per prediction (default: the config's [sample])")
    add_device_option(parser)
    add_threads_option(parser)
    parser.add_argument("--json", action="store_true", help="print JSON (key latency_ms)")
    parser.set_defaults(func=run_bench_sample)


def _positive(value: int | None, name: str) -> None:
    if value is not None and value < 1:
        raise KinpredError(f"{name} must be at least 1, got {value}")


def run_bench_train(args) -> int:
    from kinpred.devices import resolve_device, set_torch_threads
    from kinpred.training import load_config
    from kinpred.training.bench import bench_train

    set_torch_threads(args.threads)
    _positive(args.batch_size, "--batch-size")
    _positive(args.updates, "--updates")
    _positive(args.rounds, "--rounds")
    results = bench_train([load_config(path) for path in args.config], resolve_device(args.device),
                          args.batch_size, args.updates, args.rounds)
    if args.json:
        print(json.dumps(results[0] if len(results) == 1 else results))
        return 0
    for result in results:
        ratio = f", {result['ratio_to_first']:.2f}x the first's time per update" if len(results) > 1 else ""
        print(f"{result['config']} ({result['model']}, {result['representation']}) on {result['device']} "
              f"({result['threads']} threads): {result['windows_per_s']:.1f} windows/s "
              f"(batch {result['batch_size']}, median of {result['updates']} updates){ratio}")
    return 0


def run_bench_sample(args) -> int:
    from kinpred.devices import resolve_device, set_torch_threads
    from kinpred.training import load_config, load_run
    from kinpred.training.bench import DEFAULT_SAMPLERS, bench_sample, untrained_run

    set_torch_threads(args.threads)
    _positive(args.steps, "--steps")
    _positive(args.samples, "--samples")
    device = resolve_device(args.device)
    run = load_run(args.run, device) if args.run else untrained_run(load_config(args.config), device)
    sample = run.config.sample
    samplers = DEFAULT_SAMPLERS if args.steps is None else (("ddim", args.steps),)
    result = bench_sample(run, device, samplers, args.samples or sample.samples, sample.aggregate,
                          configured=args.steps is None)
    if args.json:
        print(json.dumps(result))
    else:
        timings = ", ".join(f"{name} {ms:.1f} ms" for name, ms in result["latency_ms"].items())
        print(f"{result['run']} ({result['model']}, {result['representation']}) on {result['device']} "
              f"({result['threads']} threads), batch 1, {result['samples']} sample(s): {timings}")
    return 0
