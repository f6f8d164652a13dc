"""Features <-> agent states: representations, the canonical pair frame, SO(3) projection, normalization."""

from __future__ import annotations

from collections.abc import Sequence

from kinpred.errors import KinpredError
from kinpred.representations.base import Representation
from kinpred.representations.frame import RigidTransform, canonical_transform, heading_yaw
from kinpred.representations.normalizer import Normalizer
from kinpred.representations.pair import PairCodec
from kinpred.representations.position import PositionRepresentation
from kinpred.representations.rotation import ROTATION_ENCODINGS, RotationRepresentation
from kinpred.representations.so3 import (PROJECTIONS, geodesic_distance, project_to_so3, rot6d_to_rotmat,
                                         rotmat_to_rot6d)
from kinpred.skeleton.hhi import HHI_PARENTS

REPRESENTATIONS = ("position", *ROTATION_ENCODINGS)


def check_rotations(name: str, rotations: str) -> None:
    """Raise KinpredError where ``rotations`` cannot apply to the representation ``name``: positions have none."""
    if name == "position" and rotations != "local":
        raise KinpredError("the position representation has no rotations; rotations must be 'local'")


def get_representation(name: str, parents: Sequence[int] = HHI_PARENTS, projection: str = "svd",
                       rotations: str = "local") -> Representation:
    """The representation called ``name`` ("position", "rotmat", "rot6d", "quat") for the tree ``parents``.

    ``projection`` ("svd" or "gram_schmidt") is how angle representations map features onto SO(3);
    ``rotations`` ("local" or "global") which frame their joint rotations are in (RotationRepresentation).
    """
    check_rotations(name, rotations)
    if name == "position":
        return PositionRepresentation(parents)
    if name in ROTATION_ENCODINGS:
        return RotationRepresentation(parents, name, projection, rotations)
    raise KinpredError(f"unknown representation {name!r}; expected one of {', '.join(REPRESENTATIONS)}")


def representation_label(name: str, rotations: str | None) -> str:
    """How reports name a representation: its name, with " global" for rotations in the canonical frame."""
    return name + (" global" if rotations == "global" else "")


__all__ = ["Normalizer", "PROJECTIONS", "PairCodec", "PositionRepresentation", "REPRESENTATIONS", "Representation",
           "RigidTransform", "RotationRepresentation", "canonical_transform", "check_rotations", "geodesic_distance",
           "get_representation", "heading_yaw", "project_to_so3", "representation_label", "rot6d_to_rotmat",
           "rotmat_to_rot6d"]
