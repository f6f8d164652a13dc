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


def check_angle_options(name: str, rotations: str, joint_positions: bool) -> None:
    """Raise KinpredError, its message starting with the option's name, where an option of angle representations
    cannot apply to the representation ``name``: positions have no rotations, and their features are the joint
    positions already."""
    if name == "position" and rotations != "local":
        raise KinpredError("rotations: the position representation has no rotations; rotations must be 'local'")
    if name == "position" and joint_positions:
        raise KinpredError("joint_positions: the position representation's features are joint positions "
                           "already; joint_positions must be false")


def get_representation(name: str, parents: Sequence[int] = HHI_PARENTS, projection: str = "svd",
                       rotations: str = "local", joint_positions: bool = False) -> Representation:
    """The representation called ``name`` ("position", "rotmat", "rot6d", "quat") for the tree ``parents``.

    ``projection`` ("svd" or "gram_schmidt") is how angle representations map features onto SO(3);
    ``rotations`` ("local" or "global") which frame their joint rotations are in, ``joint_positions`` whether
    their features also hold the joints' positions (RotationRepresentation).
    """
    check_angle_options(name, rotations, joint_positions)
    if name == "position":
        return PositionRepresentation(parents)
    if name in ROTATION_ENCODINGS:
        return RotationRepresentation(parents, name, projection, rotations, joint_positions)
    raise KinpredError(f"unknown representation {name!r}; expected one of {', '.join(REPRESENTATIONS)}")


def representation_label(name: str, rotations: str | None, joint_positions: bool = False) -> str:
    """How reports name a representation: its name, with " global" for rotations in the canonical frame and
    " + positions" for joint positions beside the rotations."""
    return name + (" global" if rotations == "global" else "") + (" + positions" if joint_positions else "")


__all__ = ["Normalizer", "PROJECTIONS", "PairCodec", "PositionRepresentation", "REPRESENTATIONS", "Representation",
           "RigidTransform", "RotationRepresentation", "canonical_transform", "check_angle_options", "geodesic_distance",
           "get_representation", "heading_yaw", "project_to_so3", "representation_label", "rot6d_to_rotmat",
           "rotmat_to_rot6d"]
