"""Mode recovery on ambiguous scenes: do the samples find the poses that look the same?

For a query with true pose T, the scene's symmetry gives the K poses that render identically
(``synth_scenes.Scene.symmetric_poses(T)``, the first being T). A sample "finds" a mode when it is
within ``tol_m`` metres and ``tol_deg`` degrees of it.
"""

from __future__ import annotations

import numpy as np
import torch

from reloc.geometry import rotation_error_deg

__all__ = ["mode_recovery"]


def mode_recovery(samples: np.ndarray, symmetric: np.ndarray, tol_m: float, tol_deg: float) -> tuple[float, float, int]:
    """samples (S, 4, 4) of one image, symmetric (K, 4, 4) look-alike poses ->
    (share of samples near any mode, number of modes with >= 1 sample near, K)."""
    s = np.asarray(samples, dtype=np.float64)
    sym = np.asarray(symmetric, dtype=np.float64)
    if s.ndim != 3 or sym.ndim != 3 or s.shape[1:] != (4, 4) or sym.shape[1:] != (4, 4):
        raise ValueError(f"need samples (S, 4, 4) and symmetric (K, 4, 4), got {s.shape} and {sym.shape}")
    t = np.linalg.norm(s[:, None, :3, 3] - sym[None, :, :3, 3], axis=-1)  # (S, K)
    ang = rotation_error_deg(torch.from_numpy(s[:, None, :3, :3]), torch.from_numpy(sym[None, :, :3, :3])).numpy()
    near = (t < tol_m) & (ang < tol_deg)
    return float(near.any(1).mean()), float(near.any(0).sum()), int(len(sym))
