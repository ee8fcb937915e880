"""A 3-D pose trajectory for evaluation: stamps, positions and orientations, nothing else.

Stamps are float seconds, ``sec + nanosec * 1e-9``, the number evo (the field's reference for
trajectory errors) associates on, so that pairs within ``--t-max-diff`` are the same pairs it finds.
Orientations are unit quaternions in ROS order ``(x, y, z, w)``. Records are never modified in
place: every operation returns a new trajectory.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ddr_replay.errors import UsageError
from ddr_replay.records import stamps_s  # noqa: F401  (re-exported: the stamps evo associates on)

PLANES = ("xy", "xz", "yz")


@dataclass(frozen=True, eq=False)
class PoseTrajectory:
    name: str
    t_s: np.ndarray  # (n,) float seconds, in the order recorded
    position: np.ndarray  # (n, 3) m
    orientation: np.ndarray  # (n, 4) unit quaternions (x, y, z, w)
    dropped: int = 0  # non-finite poses left out when it was made

    def __post_init__(self) -> None:
        n = self.t_s.shape[0]
        if self.position.shape != (n, 3) or self.orientation.shape != (n, 4):
            raise ValueError(
                f"{self.name}: {n} stamps, positions {self.position.shape}, orientations {self.orientation.shape}"
            )

    @classmethod
    def of(cls, name: str, t_s: npt.ArrayLike, position: npt.ArrayLike, orientation: npt.ArrayLike) -> PoseTrajectory:
        """A trajectory of finite poses: rows with a non-finite value or a zero quaternion are left out
        (``dropped`` says how many); quaternions are normalised."""
        t = np.asarray(t_s, dtype=float).reshape(-1)
        p = np.asarray(position, dtype=float).reshape(-1, 3)
        q = np.asarray(orientation, dtype=float).reshape(-1, 4)
        norm = np.linalg.norm(q, axis=1)
        ok = np.isfinite(t) & np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(q), axis=1) & (norm > 1e-12)
        return cls(name, t[ok], p[ok], q[ok] / norm[ok, None], dropped=int(ok.size - ok.sum()))

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    def select(self, index: np.ndarray | slice) -> PoseTrajectory:
        return dataclasses.replace(
            self, t_s=self.t_s[index], position=self.position[index], orientation=self.orientation[index]
        )

    def with_times(self, t_s: np.ndarray) -> PoseTrajectory:
        return dataclasses.replace(self, t_s=np.asarray(t_s, dtype=float))

    def rotations(self) -> np.ndarray:
        """(n, 3, 3) rotation matrices."""
        return rotation_matrices(self.orientation)

    def distances(self) -> np.ndarray:
        """Distance travelled from the first pose to each pose (m, 3-D)."""
        if len(self) == 0:
            return np.zeros(0)
        steps = np.linalg.norm(np.diff(self.position, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(steps)])

    def path_length(self) -> float:
        d = self.distances()
        return float(d[-1]) if d.size else 0.0

    def transformed(self, rotation: np.ndarray, translation: np.ndarray, scale: float = 1.0) -> PoseTrajectory:
        """``p -> R (s p) + t``, ``q -> R q``: the estimate moved by a Sim(3) (scale applies to positions)."""
        R = np.asarray(rotation, dtype=float)
        pos = scale * self.position @ R.T + np.asarray(translation)
        return dataclasses.replace(self, position=pos, orientation=quaternions(R @ self.rotations()))

    def projected(self, plane: str) -> PoseTrajectory:
        """The poses in a plane: the out-of-plane coordinate set to 0, and the orientation replaced by the
        rotation about the plane's normal by that axis's angle of the static-axes xyz Euler
        decomposition (for ``xy``: the yaw). evo's ``--project_to_plane``."""
        if plane not in PLANES:
            raise UsageError(f"`project_to_plane` {plane!r}: choose xy, xz or yz")
        null = {"xy": 2, "xz": 1, "yz": 0}[plane]
        pos = self.position.copy()
        pos[:, null] = 0.0
        angle = static_xyz_euler(self.rotations())[:, null]
        q = np.zeros((len(self), 4))
        q[:, null], q[:, 3] = np.sin(angle / 2), np.cos(angle / 2)
        return dataclasses.replace(self, position=pos, orientation=q)

    def z_span(self) -> float:
        return float(np.ptp(self.position[:, 2])) if len(self) else 0.0


def rotation_matrices(q: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices of unit quaternions (x, y, z, w)."""
    x, y, z, w = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )


def homogeneous(traj: PoseTrajectory) -> np.ndarray:
    """(n, 4, 4) SE(3) matrices of the poses."""
    T = np.zeros((len(traj), 4, 4))
    T[:, :3, :3] = traj.rotations()
    T[:, :3, 3] = traj.position
    T[:, 3, 3] = 1.0
    return T


def se3_inverse(T: np.ndarray) -> np.ndarray:
    R = T[..., :3, :3]
    Rt = np.swapaxes(R, -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def quaternions(R: np.ndarray) -> np.ndarray:
    """(n, 4) unit quaternions (x, y, z, w, w >= 0) of (n, 3, 3) rotation matrices, by the largest of
    the four diagonal combinations (Shepperd's method: no loss of precision at any angle)."""
    R = np.asarray(R, dtype=float).reshape(-1, 3, 3)
    tr = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    cand = np.stack([R[:, 0, 0], R[:, 1, 1], R[:, 2, 2], tr], axis=1)
    k = np.argmax(cand, axis=1)
    q = np.empty((R.shape[0], 4))
    for c in range(3):  # x, y or z largest
        m = k == c
        if not m.any():
            continue
        i, j, l = c, (c + 1) % 3, (c + 2) % 3
        r = R[m]
        q[m, i] = 1 - tr[m] + 2 * r[:, i, i]
        q[m, j] = r[:, j, i] + r[:, i, j]
        q[m, l] = r[:, l, i] + r[:, i, l]
        q[m, 3] = r[:, l, j] - r[:, j, l]
    m = k == 3
    if m.any():
        r = R[m]
        q[m, 0] = r[:, 2, 1] - r[:, 1, 2]
        q[m, 1] = r[:, 0, 2] - r[:, 2, 0]
        q[m, 2] = r[:, 1, 0] - r[:, 0, 1]
        q[m, 3] = 1 + tr[m]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    unit: np.ndarray = np.where(q[:, 3:] < 0, -q, q)
    return unit


def rotation_angles(R: np.ndarray) -> np.ndarray:
    """The rotation angle (rad, in [0, pi]) of each (n, 3, 3) rotation matrix: the norm of its rotation
    vector, through the quaternion (accurate near 0 and near pi, where arccos of the trace is not)."""
    q = quaternions(R)
    angles: np.ndarray = 2.0 * np.arctan2(np.linalg.norm(q[:, :3], axis=1), np.abs(q[:, 3]))
    return angles


def static_xyz_euler(R: np.ndarray) -> np.ndarray:
    """(n, 3) angles (a, b, c) of ``R = Rz(c) Ry(b) Rx(a)``: rotations about the static x, y, z axes in
    that order (for xy-planar data, c is the yaw)."""
    b = np.arcsin(np.clip(-R[:, 2, 0], -1.0, 1.0))
    a = np.arctan2(R[:, 2, 1], R[:, 2, 2])
    c = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    lock = np.abs(R[:, 2, 0]) > 1 - 1e-12  # gimbal lock: put it all into a
    a = np.where(lock, np.arctan2(-R[:, 1, 2], R[:, 1, 1]), a)
    c = np.where(lock, 0.0, c)
    return np.column_stack([a, b, c])
