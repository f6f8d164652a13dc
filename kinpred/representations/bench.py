"""``kinpred bench representations``: cost of each representation on pair windows (features, encode/decode time).

Encode = world states -> canonical frame -> pair features (PairCodec.encode); decode = pair features ->
SO(3) projection -> FK -> world states (PairCodec.decode). Random HHI poses and offsets, float32, so the
figures are speed and size only (synthetic), never accuracy on HHI-Assist.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass

import torch

from kinpred.devices import resolve_device, set_torch_threads
from kinpred.errors import KinpredError
from kinpred.representations import REPRESENTATIONS, PairCodec, get_representation
from kinpred.skeleton.fk import ForwardKinematics
from kinpred.skeleton.fk_bench import best_seconds
from kinpred.skeleton.hhi import HHI_PARENTS
from kinpred.skeleton.rotations import rotvec_to_rotmat
from kinpred.skeleton.skeleton import AgentState


@dataclass
class RepresentationBenchResult:
    name: str
    projection: str
    dim: int
    features_per_window: int
    windows: int
    device: str
    encode_windows_per_s: float
    decode_windows_per_s: float
    max_round_trip_err_m: float


def random_pair(windows: int, frames: int, generator: torch.Generator, device: torch.device):
    """(CG, CR) random HHI states (windows, frames, ...), float32, offsets ~ 15 cm, positions by FK."""
    fk = ForwardKinematics(HHI_PARENTS)
    agents = []
    for _ in range(2):
        rotations = rotvec_to_rotmat(torch.randn(windows, frames, 21, 3, generator=generator))
        offsets = torch.randn(windows, 21, 3, generator=generator) * 0.15
        root = torch.randn(windows, frames, 3, generator=generator)
        positions = fk.positions(rotations, offsets[:, None], root)
        agents.append(AgentState(positions, root, rotations, offsets).to(device))
    return agents


def bench_representations(windows: int = 256, frames: int = 48, observed: int = 24, device: str = "cpu",
                          repeats: int = 3, seed: int = 0) -> list[RepresentationBenchResult]:
    """Time PairCodec encode and decode of ``windows`` pair windows for every representation and projection.

    All calls take turns within each timing round, so the ratios between them are measured under one load.
    """
    dev = torch.device(device)
    cg, cr = random_pair(windows, frames, torch.Generator().manual_seed(seed), dev)
    codecs = {(name, projection): PairCodec(get_representation(name, projection=projection), observed)
              for name in REPRESENTATIONS
              for projection in (("svd", "gram_schmidt") if name in ("rotmat", "rot6d") else ("svd",))}
    calls, errors = {}, {}
    with torch.no_grad():
        for key, codec in codecs.items():
            features, transform = codec.encode(cg, cr)
            decoded = codec.decode(features, cg.offsets, cr.offsets, transform)
            errors[key] = max((d.positions - s.positions).norm(dim=-1).max().item() for d, s in zip(decoded, (cg, cr)))
            calls[(*key, "encode")] = lambda codec=codec: codec.encode(cg, cr)
            calls[(*key, "decode")] = lambda codec=codec, f=features, t=transform: codec.decode(f, cg.offsets,
                                                                                              cr.offsets, t)
        seconds = best_seconds(calls, repeats, dev)
    return [RepresentationBenchResult(name, projection if codec.representation.is_angle else "-",
                                      codec.representation.dim, frames * 2 * codec.representation.dim, windows,
                                      str(dev), windows / seconds[(name, projection, "encode")],
                                      windows / seconds[(name, projection, "decode")], errors[(name, projection)])
            for (name, projection), codec in codecs.items()]


def register_bench(bench_subparsers) -> None:
    parser = bench_subparsers.add_parser("representations",
                                         help="features per window and encode/decode windows/s per representation")
    parser.add_argument("--windows", type=int, default=256, help="pair windows per call (default 256, one batch)")
    parser.add_argument("--frames", type=int, default=48, help="frames per window (default 48 = 24 + 24)")
    parser.add_argument("--device", default="cpu", help="torch device (default cpu)")
    parser.add_argument("--repeats", type=int, default=3, help="timed calls (best is kept)")
    parser.add_argument("--threads", type=int, default=None,
                        help="torch CPU threads (default: torch's; 1 gives steadier figures on a shared machine)")
    parser.add_argument("--json", action="store_true", help="print JSON lines")
    parser.set_defaults(func=_run)


def _run(args) -> int:
    if args.windows < 1 or args.frames < 2 or args.repeats < 1:
        raise KinpredError("--windows and --repeats must be positive and --frames at least 2")
    resolve_device(args.device)
    set_torch_threads(args.threads)
    results = bench_representations(args.windows, args.frames, args.frames // 2, args.device, args.repeats)
    for r in results:
        if args.json:
            print(json.dumps(asdict(r)))
        else:
            print(f"{r.name:8s} {r.projection:12s} dim {r.dim:3d}, {r.features_per_window:5d} features/window; "
                  f"encode {r.encode_windows_per_s:8,.0f} windows/s, decode {r.decode_windows_per_s:8,.0f} windows/s "
                  f"({r.windows} windows, {r.device}); round trip {r.max_round_trip_err_m:.1e} m")
    return 0
