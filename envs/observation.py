"""Observations of ``CVAEReloc-v0``: the space and the per-camera quantities computed from the CVAE's output.

:func:`summarize` turns the samples of k cameras into the observation entries and the info entries
that compare them with the true poses (batched, float64 on the CPU, the same arithmetic for every
batch size, so a camera's numbers do not depend on how many cameras share the batch).
"""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces

from reloc.geometry import matrix_to_quaternion_wxyz, medoid_pose, rotation_error_deg

__all__ = [
    "UNCERTAINTY_BOUNDS",
    "UNCERTAINTY_SOURCES",
    "NON_FINITE_UNCERTAINTY",
    "CHANGE_BOUNDS",
    "observation_space",
    "summarize",
    "symlog",
    "observed_uncertainty",
]

UNCERTAINTY_SOURCES = ("score", "cycle", "gap", "exact")
"""What the env observes as its raw uncertainty u (``uncertainty=``), all from the CVAE (reloc.methods.cvae):

| source | raw u | decoder rows per view |
|---|---|---|
| ``"score"`` (default, the paper's) | -score (nats) | N M |
| ``"cycle"`` | median_i distance (m) of y_hat_i to f(E[q(z given y_hat_i)], x) | 2 N (+ N encoder rows) |
| ``"gap"`` | exact - score (nats): the encoder-decoder disagreement | N M + ~3600 + 2304 N |
| ``"exact"`` | -mean_i exact log p(y_hat_i given x) (nats), by quadrature | ~3600 + 2304 N |
"""

UNCERTAINTY_BOUNDS = (-710.0, 710.0)
"""The observation space of ``uncertainty`` = symlog(u): every finite float64 maps inside (symlog of the
largest float64 is 709.78), so no observation sits at a bound; a non-finite u maps to the upper bound."""

NON_FINITE_UNCERTAINTY = UNCERTAINTY_BOUNDS[1]
"""The observed value of a non-finite raw uncertainty (a score of -inf or NaN): never NaN."""


def symlog(x: np.ndarray) -> np.ndarray:
    """sign(x) log(1 + |x|): monotone, the identity's slope at 0, logarithmic for |x| >> 1. float64."""
    x = np.asarray(x, dtype=np.float64)
    return np.sign(x) * np.log1p(np.abs(x))


def observed_uncertainty(raw: np.ndarray) -> np.ndarray:
    """The observed uncertainty U = symlog(u) of raw uncertainties u (k,) -> (k,) float64, in the bounds;
    a non-finite u maps to :data:`NON_FINITE_UNCERTAINTY`."""
    u = np.asarray(raw, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return np.where(np.isfinite(u), symlog(np.where(np.isfinite(u), u, 0.0)), NON_FINITE_UNCERTAINTY)


CHANGE_BOUNDS = (UNCERTAINTY_BOUNDS[0] - UNCERTAINTY_BOUNDS[1], UNCERTAINTY_BOUNDS[1] - UNCERTAINTY_BOUNDS[0])
"""The space of ``uncertainty_change`` = U_t - U_(t-1) (``observe_change=True``): the difference of two
observed uncertainties."""


def observation_space(
    n_samples: int, t_lo: np.ndarray, t_hi: np.ndarray, image_size: int | None, change: bool = False
) -> spaces.Dict:
    """The single-camera observation space (``image_size`` None: no image entry; ``change``: with
    ``uncertainty_change``)."""
    N = n_samples
    sample_lo = np.concatenate([np.tile(t_lo, (N, 1)), np.tile([0.0, -1, -1, -1], (N, 1))], 1)
    sample_hi = np.concatenate([np.tile(t_hi, (N, 1)), np.ones((N, 4))], 1)
    obs = {
        "pose_samples": spaces.Box(sample_lo.astype(np.float32), sample_hi.astype(np.float32), dtype=np.float32),
        "uncertainty": spaces.Box(*UNCERTAINTY_BOUNDS, shape=(1,), dtype=np.float32),
        "sample_spread": spaces.Box(0.0, np.array([np.linalg.norm(t_hi - t_lo), 180.0], np.float32), dtype=np.float32),
    }
    if change:
        obs["uncertainty_change"] = spaces.Box(*CHANGE_BOUNDS, shape=(1,), dtype=np.float32)
    if image_size is not None:
        obs["image"] = spaces.Box(0, 255, (image_size, image_size, 3), dtype=np.uint8)
    return spaces.Dict(obs)


def summarize(
    samples_world_from_cam: torch.Tensor,
    true_world_from_cam: np.ndarray,
    t_lo: np.ndarray,
    t_hi: np.ndarray,
    spread_high: np.ndarray,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """samples (k, N, 4, 4), true poses (k, 4, 4) -> (observation entries, info entries), all batched.

    Observation: ``pose_samples`` (k, N, 7) float32 (centre clipped to [t_lo, t_hi], quaternion wxyz
    with qw >= 0) and ``sample_spread`` (k, 2) float32 (RMS centre distance to the mean, m; mean rotation
    to the medoid, deg). Info: errors of the medoid and of the closest sample (k,) float64.
    """
    S = samples_world_from_cam.detach().to("cpu", torch.float64)
    T = torch.as_tensor(true_world_from_cam, dtype=torch.float64)
    point = medoid_pose(S)  # (k, 4, 4)
    centres = S[..., :3, 3]  # (k, N, 3)
    t_err = (point[:, :3, 3] - T[:, :3, 3]).norm(dim=-1)
    r_err = rotation_error_deg(point, T)
    s_t = (centres - T[:, None, :3, 3]).norm(dim=-1)  # (k, N)
    s_r = rotation_error_deg(S, T[:, None].expand_as(S))
    spread_t = ((centres - centres.mean(1, keepdim=True)) ** 2).sum(-1).mean(-1).sqrt()
    spread_r = rotation_error_deg(S, point[:, None].expand_as(S)).mean(-1)
    quat = matrix_to_quaternion_wxyz(S[..., :3, :3])  # (k, N, 4)
    lo, hi = torch.as_tensor(t_lo, dtype=torch.float64), torch.as_tensor(t_hi, dtype=torch.float64)
    pose_samples = torch.cat([centres.clamp(lo, hi), quat], -1).numpy().astype(np.float32)
    spread = np.clip(torch.stack([spread_t, spread_r], -1).numpy().astype(np.float32), 0, spread_high)
    obs = {"pose_samples": pose_samples, "sample_spread": spread}
    info = {
        "t_err_m": t_err.numpy(),
        "r_err_deg": r_err.numpy(),
        "closest_t_err_m": s_t.min(-1).values.numpy(),
        "closest_r_err_deg": s_r.min(-1).values.numpy(),
    }
    return obs, info
