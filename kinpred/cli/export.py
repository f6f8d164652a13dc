"""``kinpred export``: robot-ready files.

- ``kinpred export FILE.bvh --out DIR [--unit U]``: ``DIR/<stem>.urdf`` and ``DIR/<stem>.motion.csv``.
"""

from __future__ import annotations

from pathlib import Path

from kinpred.errors import KinpredError
from kinpred.export import export_motion
from kinpred.skeleton.bvh import UNITS, read_bvh


def register(subparsers) -> None:
    parser = subparsers.add_parser("export", help="export a BVH file (or a prediction) as URDF + motion CSV")
    parser.add_argument("bvh", type=Path, nargs="?", help="a .bvh file to export")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--unit", default="m",
                        help=f"length unit of the BVH file's numbers: {', '.join(UNITS)} (default m)")
    parser.set_defaults(func=run)


def run(args) -> int:
    if args.bvh is None:
        raise KinpredError("give a BVH file to export")
    urdf_path, csv_path = export_motion(read_bvh(args.bvh, unit=args.unit), args.out, args.bvh.stem)
    print(f"wrote {urdf_path} and {csv_path}")
    return 0
