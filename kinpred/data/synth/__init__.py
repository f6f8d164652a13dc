"""Synthetic assistive-interaction data in the HHI-Assist format (the stand-in for the real dataset).

``generate_dataset(out_dir, preset, seed)`` writes BVH takes and ``manifest.csv``; the modules build it up:
anthropometry (subjects), profiles (time profiles), poses (IK and FK), coupling (contact, leaning,
reaction), tasks (one function per maneuver family), noise (mocap jitter), dataset (presets, writing).
"""

from kinpred.data.synth.dataset import MANEUVERS, PRESETS, generate_dataset, generate_take, preset_specs

__all__ = ["MANEUVERS", "PRESETS", "generate_dataset", "generate_take", "preset_specs"]
