"""``kinpred index DIR``: index a dataset folder and write ``DIR/manifest.csv``.

HHI-Assist (the default): ``kinpred index DIR [--skip-bad] [--rebuild]``. Any other BVH recordings:
``kinpred index DIR --agents 1|2 [--unit U] [--up y|z] [--split-by COLUMN] [--roles A,B] [--pair-pattern RE]``
drafts ``DIR/dataset.toml`` and ``DIR/manifest.csv`` (kinpred.data.dataset); with ``--skeleton S.toml`` the
folder's position files (.csv, .npz; kinpred.data.keypoints) instead of BVH files, in the skeleton's unit and
up axis. Once they exist, ``kinpred index DIR`` checks them.
"""

from __future__ import annotations

import sys
from pathlib import Path

from kinpred.choices import DEFAULT_PAIR_PATTERN, POSITION_PAIR_PATTERN, UNITS
from kinpred.errors import KinpredError


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "index", help="index a dataset folder into DIR/manifest.csv (HHI-Assist, or any BVH files with --agents)",
        description="Index <DIR>/<pair>/<two BVH files per take> (HHI-Assist). An existing manifest.csv is "
                    "authoritative: its takes are checked and it is left as it is (use --rebuild to index from "
                    "file names). With --agents, draft dataset.toml and manifest.csv for any folder of BVH files.")
    parser.add_argument("dir", type=Path, help="dataset folder")
    parser.add_argument("--skip-bad", action="store_true",
                        help="list bad takes as skipped instead of stopping at the first")
    parser.add_argument("--rebuild", action="store_true",
                        help="ignore an existing manifest.csv (and dataset.toml) and index again (overwrites them)")
    parser.add_argument("--agents", type=int, choices=(1, 2),
                        help="not HHI-Assist: people per take; drafts dataset.toml and manifest.csv")
    parser.add_argument("--unit", default="m", help="with --agents: the files' length unit, m, cm, mm, inch or "
                                                    "meters per unit (default m)")
    parser.add_argument("--up", choices=("y", "z"), default="y", help="with --agents: the files' up axis (default y)")
    parser.add_argument("--split-by", default="group",
                        help="with --agents: the manifest column for the drafted 80/10/10 split, group (the "
                             "folder under DIR, or the take for files directly in DIR) or take (default group)")
    parser.add_argument("--roles", help="with --agents: comma-separated role names (default person, or the two "
                                        "agent names the pair pattern finds)")
    parser.add_argument("--pair-pattern",
                        help="with --agents 2: regex on file names with the groups take and agent "
                             f"(default {DEFAULT_PAIR_PATTERN!r}, with --skeleton {POSITION_PAIR_PATTERN!r})")
    parser.add_argument("--skeleton", type=Path,
                        help="with --agents: the files are position files (.csv, .npz) of this skeleton (a TOML "
                             "file with a [skeleton] table; its unit and up replace --unit and --up)")
    parser.set_defaults(func=run)


def run(args) -> int:
    if args.agents is not None:
        return _draft(args)
    if args.skeleton is not None:
        raise KinpredError("--skeleton goes with --agents (drafting a dataset of position files)")
    from kinpred.data.index import MANIFEST_NAME, index_dataset
    from kinpred.data.manifest import write_manifest

    manifest = args.dir / MANIFEST_NAME
    result = index_dataset(args.dir, skip_bad=args.skip_bad, use_manifest=not args.rebuild)
    for warning in result.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    for name, reason in result.skipped:
        print(f"skipped {name}: {reason}", file=sys.stderr)
    skipped = f", {len(result.skipped)} skipped" if result.skipped else ""
    if result.from_manifest:
        print(f"{manifest}: {len(result.takes)} takes checked{skipped} (manifest present: left unchanged)")
    else:
        write_manifest(manifest, result.takes)
        print(f"indexed {len(result.takes)} takes{skipped} -> {manifest}")
    return 0


def _draft(args) -> int:
    from kinpred.data.dataset import DESCRIPTION_NAME, draft_dataset, write_dataset_manifest, write_description
    from kinpred.data.index import MANIFEST_NAME, check_described_files
    from kinpred.data.keypoints import load_skeleton

    description_path, manifest = args.dir / DESCRIPTION_NAME, args.dir / MANIFEST_NAME
    if (description_path.exists() or manifest.exists()) and not args.rebuild:
        raise KinpredError(f"{DESCRIPTION_NAME} or {MANIFEST_NAME} exists: check it with `kinpred index DIR`, "
                           "or pass --rebuild to draft both again", path=args.dir)
    roles = tuple(role.strip() for role in args.roles.split(",")) if args.roles else None
    unit = args.unit if args.unit in UNITS else _number(args.unit)
    skeleton = None if args.skeleton is None else load_skeleton(args.skeleton)
    description, takes, columns = draft_dataset(args.dir, args.agents, unit, args.up, args.split_by, roles,
                                                args.pair_pattern, skeleton)
    for warning in check_described_files(args.dir, takes, description):
        print(f"warning: {warning}", file=sys.stderr)
    write_description(description_path, description)
    write_dataset_manifest(manifest, takes, columns)
    splits = description.splits
    kind = "" if skeleton is None else f" ({skeleton.num_joints}-joint position files)"
    print(f"indexed {len(takes)} takes{kind} of {args.agents} agent(s) ({', '.join(description.roles)}), unit "
          f"{description.unit}, {description.up} up; split by {splits.column}: {len(splits.train)} train, "
          f"{len(splits.val)} val, "
          f"{len(splits.test)} test -> {description_path}, {manifest}")
    return 0


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise KinpredError(f"--unit must be one of {', '.join(UNITS)} or meters per unit as a number, "
                           f"got {text!r}") from None
