"""Joint-angle representations: root translation + one rotation encoding per joint, decoded through FK.

The three encodings (rotation matrix, 6D, quaternion) differ only in how one rotation becomes numbers
and back, so one class takes the encoding as a parameter.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch

from kinpred.errors import KinpredError
from kinpred.representations.base import POSITION_FLOOR_M, ROTATION_FLOOR, Representation
from kinpred.representations.so3 import check_projection, project_to_so3, rot6d_to_rotmat, rotmat_to_rot6d
from kinpred.skeleton.rotations import quat_to_rotmat, rotmat_to_quat
from kinpred.skeleton.skeleton import AgentState

_IDENTITY_QUAT = (0.0, 0.0, 0.0, 1.0)
_MIN_QUAT_NORM = 1e-8


def _rotmat_to_features(rotmats: torch.Tensor) -> torch.Tensor:
    return rotmats.flatten(-2)


def _rotmat_from_features(features: torch.Tensor, projection: str) -> torch.Tensor:
    return project_to_so3(features.unflatten(-1, (3, 3)), projection)


def _quat_to_features(rotmats: torch.Tensor) -> torch.Tensor:
    """Unit quaternions (x, y, z, w) with w >= 0: q and -q are the same rotation, so pick one sign."""
    quats = rotmat_to_quat(rotmats)
    return torch.where(quats[..., 3:] < 0, -quats, quats)


def _quat_from_features(features: torch.Tensor, projection: str) -> torch.Tensor:
    """Any 4-vector -> rotation; normalizing is the projection (a zero vector means the identity)."""
    del projection  # the quaternion's projection onto unit length is unique
    too_short = torch.linalg.vector_norm(features, dim=-1, keepdim=True) < _MIN_QUAT_NORM
    identity = features.new_tensor(_IDENTITY_QUAT).expand_as(features)
    return quat_to_rotmat(torch.where(too_short, identity, features))


@dataclass(frozen=True)
class RotationEncoding:
    """How one rotation (3, 3) becomes ``size`` numbers and how any ``size`` numbers become a rotation."""

    name: str
    size: int
    to_features: Callable[[torch.Tensor], torch.Tensor]
    from_features: Callable[[torch.Tensor, str], torch.Tensor]


ROTATION_ENCODINGS: dict[str, RotationEncoding] = {
    "rotmat": RotationEncoding("rotmat", 9, _rotmat_to_features, _rotmat_from_features),
    "rot6d": RotationEncoding("rot6d", 6, rotmat_to_rot6d, rot6d_to_rotmat),
    "quat": RotationEncoding("quat", 4, _quat_to_features, _quat_from_features),
}


ROTATION_FRAMES = ("local", "global")


class RotationRepresentation(Representation):
    """Features per frame: root token = root translation (3) + root rotation (k), then k per other joint.

    k = 9 (rotmat), 6 (rot6d) or 4 (quat). ``rotations``: each joint's rotation relative to its parent
    ("local", the BVH's and the URDF's joint angles) or in the frame the features are in ("global": R_parent ·
    R_local down the tree, so a hand that keeps its orientation while the trunk leans keeps its features).
    With ``joint_positions`` each other joint's token holds, after its rotation, its position relative to the
    pelvis (3, as the position representation's): a model then sees where every joint (the partner's hands,
    its trunk) is without composing the FK itself.
    Decoding reads the rotations only: it projects every rotation onto SO(3) (``projection``: "svd" or
    "gram_schmidt"; quaternions are normalized) and computes positions by FK with the subject's offsets (global
    rotations directly, p_j = p_parent + R_parent offsets[j]; their local ones, R_parentᵀ R_joint, exact on SO(3),
    for the state), so decoded link lengths equal the offsets' exactly.
    """

    is_angle = True

    def __init__(self, parents: Sequence[int], encoding: str, projection: str = "svd", rotations: str = "local",
                 joint_positions: bool = False):
        super().__init__(parents)
        if encoding not in ROTATION_ENCODINGS:
            raise KinpredError(f"unknown rotation encoding {encoding!r}; "
                               f"expected one of {', '.join(ROTATION_ENCODINGS)}")
        if rotations not in ROTATION_FRAMES:
            raise KinpredError(f"unknown rotations {rotations!r}; expected one of {', '.join(ROTATION_FRAMES)}")
        self.encoding = ROTATION_ENCODINGS[encoding]
        self.projection = check_projection(projection)
        self.rotations = rotations
        self.joint_positions = joint_positions
        self.name = encoding

    @property
    def _token_width(self) -> int:
        """Features of a non-root token: its rotation (+ its position)."""
        return self.encoding.size + 3 * self.joint_positions

    @property
    def token_slices(self) -> tuple[slice, ...]:
        k, width = self.encoding.size, self._token_width
        starts = [3 + k + width * j for j in range(self.num_joints - 1)]
        return (slice(0, 3 + k),) + tuple(slice(start, start + width) for start in starts)

    def _non_root_tokens(self, features: torch.Tensor) -> torch.Tensor:
        """(..., J-1, width) view of the non-root tokens of features (..., dim)."""
        return features[..., 3 + self.encoding.size:].unflatten(-1, (self.num_joints - 1, self._token_width))

    @property
    def feature_floor(self) -> torch.Tensor:
        """(dim,) 1 mm for the root translation (and joint positions), 0.01 for every rotation entry."""
        k, floor = self.encoding.size, torch.full((self.dim,), POSITION_FLOOR_M)
        floor[3:3 + k] = ROTATION_FLOOR
        self._non_root_tokens(floor)[:, :k] = ROTATION_FLOOR
        return floor

    def encode(self, state: AgentState) -> torch.Tensor:
        self._check_state(state)
        if state.local_rotations is None:
            raise KinpredError(f"{self.name} representation needs local rotations; this state has positions "
                               "only (e.g. a position-model prediction)")
        rotations = state.local_rotations
        if self.rotations == "global":
            rotations = self.fk.global_rotations(rotations)
        features = self.encoding.to_features(rotations)                            # (..., T, J, k)
        tokens = features[..., 1:, :]
        if self.joint_positions:
            tokens = torch.cat((tokens, state.positions[..., 1:, :] - state.positions[..., :1, :]), dim=-1)
        return torch.cat((state.root_translation, features[..., 0, :], tokens.flatten(-2)), dim=-1)

    def decode(self, features: torch.Tensor, offsets: torch.Tensor) -> AgentState:
        self._check_features(features, offsets)
        root_translation = features[..., :3]
        k = self.encoding.size
        encoded = torch.cat((features[..., None, 3:3 + k], self._non_root_tokens(features)[..., :k]), dim=-2)
        rotations = self.encoding.from_features(encoded, self.projection)
        offsets_per_frame = offsets[..., None, :, :]
        if self.rotations == "global":
            positions = self.fk.positions_from_global(rotations, offsets_per_frame, root_translation)
            return AgentState(positions, root_translation, self.fk.local_rotations(rotations), offsets)
        positions = self.fk.positions(rotations, offsets_per_frame, root_translation)
        return AgentState(positions, root_translation, rotations, offsets)
