"""``PathPoints``: nominal camera states along a path (the unit scene families and OOD offsets share)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PathPoints"]


@dataclass(frozen=True)
class PathPoints:
    """Nominal camera states along a path: ``position`` (n, 3), ``yaw`` (n,), ``pitch`` (n,),
    and ``lateral`` (n, 3): the horizontal unit vector used for sideways jitter/offsets."""

    position: np.ndarray
    yaw: np.ndarray
    pitch: np.ndarray
    lateral: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.yaw)
        if (
            np.shape(self.position) != (n, 3)
            or np.shape(self.pitch) != (n,)
            or np.shape(self.lateral) != (n, 3)
            or np.ndim(self.yaw) != 1
        ):
            raise ValueError(
                "PathPoints needs position (n, 3), yaw (n,), pitch (n,), lateral (n, 3); got "
                f"{np.shape(self.position)}, {np.shape(self.yaw)}, {np.shape(self.pitch)}, {np.shape(self.lateral)}"
            )

    def __len__(self) -> int:
        return len(self.yaw)

    def poses(self, roll: np.ndarray | None = None) -> np.ndarray:
        """``world_from_cam`` (n, 4, 4) with ``R = Ry(yaw) Rx(pitch) Rz(roll)``."""
        n = len(self.yaw)
        roll = np.zeros(n) if roll is None else roll
        cy, sy = np.cos(self.yaw), np.sin(self.yaw)
        cp, sp = np.cos(self.pitch), np.sin(self.pitch)
        cr, sr = np.cos(roll), np.sin(roll)
        Ry = np.zeros((n, 3, 3))
        Ry[:, 0, 0], Ry[:, 0, 2], Ry[:, 1, 1], Ry[:, 2, 0], Ry[:, 2, 2] = cy, sy, 1.0, -sy, cy
        Rx = np.zeros((n, 3, 3))
        Rx[:, 0, 0], Rx[:, 1, 1], Rx[:, 1, 2], Rx[:, 2, 1], Rx[:, 2, 2] = 1.0, cp, -sp, sp, cp
        Rz = np.zeros((n, 3, 3))
        Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = cr, -sr, sr, cr, 1.0
        T = np.tile(np.eye(4), (n, 1, 1))
        T[:, :3, :3] = Ry @ Rx @ Rz
        T[:, :3, 3] = self.position
        return T
