"""``kinpred train --config C [--data DIR] [--out RUN] [--device auto|cpu|cuda] [--epochs N] [--resume]``.

Under ``torchrun --nproc_per_node N -m kinpred train ...`` every process trains a shard (DDP); rank 0 writes.
"""

from __future__ import annotations

import os
from pathlib import Path

from kinpred.training import load_config, train


def register(subparsers) -> None:
    parser = subparsers.add_parser("train", help="train a predictor from a TOML run config")
    parser.add_argument("--config", type=Path, required=True, help="run config (configs/*.toml)")
    parser.add_argument("--data", type=Path, default=Path("data/demo"),
                        help="dataset folder with manifest.csv (default data/demo)")
    parser.add_argument("--out", type=Path, help="run folder (default runs/<config name>)")
    parser.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"))
    parser.add_argument("--epochs", type=int, help="override the config's train.epochs")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.set_defaults(func=run)


def run(args) -> int:
    config = load_config(args.config)
    out = args.out if args.out is not None else Path("runs") / config.name
    run_dir = train(config, args.data, out, device=args.device, epochs=args.epochs, resume=args.resume,
                    progress=not args.no_progress)
    if int(os.environ.get("RANK", "0")) == 0:
        print(f"trained {config.name}: {run_dir}")
    return 0
