"""The names a user picks from on the command line, and the defaults it shows, defined here (no torch, no numpy) so that
``kinpred --help`` can list them without importing the libraries that use them."""

from __future__ import annotations

# Length units of a BVH file's numbers, in meters (kinpred.skeleton.bvh).
UNITS: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254}
# Generator presets (kinpred.data.synth).
PRESETS: tuple[str, ...] = ("tiny", "demo", "full")
# How evaluation combines N samples per window (kinpred.evaluation.evaluate); "best" is the oracle.
AGGREGATES: tuple[str, ...] = ("mean", "median", "best")
# A diffusion model's samplers (kinpred.models.diffusion.SAMPLERS).
SAMPLER_NAMES: tuple[str, ...] = ("ddim", "ddpm")
# An evaluation plan's split names and the data splits (kinpred.data.splits) they evaluate on.
EVALUATION_SPLITS: dict[str, str] = {"test": "test", "val": "val", "generalization": "generalization_test"}
# What `kinpred evaluate --ablate` takes away (kinpred.evaluation.evaluate): the learned network's contribution, or
# the partner's information (every partner a stranger, kinpred.data.WindowSet.with_stranger_partners).
ABLATIONS: tuple[str, ...] = ("network", "partner")
# Whose partners a run trains and is evaluated with (a run config's data.partners, a plan entry's partners).
PARTNERS: tuple[str, ...] = ("recorded", "strangers")
# Parameter-free baselines (kinpred.training.run.baseline_run).
BASELINES: tuple[str, ...] = ("zero_vel", "const_vel")
# URDF joint limits (kinpred.skeleton.limits): AAOS ranges of motion, or +-pi.
LIMIT_KINDS: tuple[str, ...] = ("anatomical", "wide")
# The body mass (kg) that scales the URDF's segment masses when none is given (kinpred.skeleton.inertia).
DEFAULT_BODY_MASS_KG = 70.0
# The joint speed (rad/s) above which an export reports a joint; also each URDF revolute's velocity limit.
VELOCITY_LIMIT_RAD_S = 10.0
# How `kinpred index --agents 2` pairs two people's files by name (kinpred.data.dataset): take and agent groups.
DEFAULT_PAIR_PATTERN = r"(?P<take>.+)_(?P<agent>[^_]+)\.bvh"
# The same for position files (kinpred index --skeleton): <take>_<agent>.csv or .npz.
POSITION_PAIR_PATTERN = r"(?P<take>.+)_(?P<agent>[^_]+)\.(csv|npz)"
# How strongly each synthetic agent responds to its partner (kinpred.data.synth; 0: not beyond its own past).
DEFAULT_COUPLING = 1.0
# A skeleton fit to recorded positions whose residual p95 exceeds this (mm) is flagged (kinpred.skeleton.fit).
POSITION_FIT_TOLERANCE_MM = 10.0
