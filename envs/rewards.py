"""Rewards of ``CVAEReloc-v0``: small named functions in a registry (``reward=`` picks one by name).

A reward function takes the batched outcome of one step of k cameras and the env's reward
parameters and returns ``(reward (k,) float64, terminated (k,) bool)``::

    @register_reward("stay_on_map")
    def stay_on_map(step: StepOutcome, params: RewardParams):
        return -step.info["distance_to_map_deg"] / 45.0 - params.step_cost, np.zeros(step.size, bool)

Built in:

| name | reward | terminates | uses ground truth |
|---|---|---|---|
| ``confident_correct`` | ``gain * clip(U_prev - U, -10, 10) - step_cost``, ``+ success_bonus`` on success | on success | yes (success) |
| ``uncertainty`` | ``gain * clip(U_prev - U, -10, 10) - step_cost`` | never | no |
| ``confident`` | ``gain * clip(U_prev - U, -10, 10) - step_cost``, ``+ success_bonus`` when confident | when confident | no |
| ``error`` | ``-t_err_m - step_cost``, ``+ success_bonus`` on success | on success | yes |

U is the observed uncertainty; success = the point estimate (medoid of the samples) is within
``success_t_m`` / ``success_r_deg`` of the true pose and u < ``confident_uncertainty``; confident =
``info["confident"]``, u < ``confident_uncertainty`` (the raw uncertainty; no ground truth).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

__all__ = [
    "StepOutcome",
    "RewardParams",
    "RewardFn",
    "REWARDS",
    "register_reward",
    "get_reward",
    "UNCERTAINTY_DROP_CLIP",
]

UNCERTAINTY_DROP_CLIP = 10.0
"""The uncertainty term uses clip(U_prev - U, -10, 10): one frame's outlier score cannot dominate a return."""


@dataclass(frozen=True)
class StepOutcome:
    """What a reward may read about one step of k cameras (arrays of shape (k,)).

    ``info`` holds every per-camera info entry of the step (``t_err_m``, ``distance_to_map_m``, ...,
    see the env docstring) as (k,)-shaped arrays (``world_from_cam``: (k, 4, 4)).
    """

    uncertainty: np.ndarray
    previous_uncertainty: np.ndarray
    success: np.ndarray
    info: Mapping[str, np.ndarray]

    @property
    def size(self) -> int:
        return len(self.uncertainty)

    @property
    def uncertainty_drop(self) -> np.ndarray:
        """clip(U_prev - U, -10, 10) (k,): positive when the camera became more certain."""
        return np.clip(self.previous_uncertainty - self.uncertainty, -UNCERTAINTY_DROP_CLIP, UNCERTAINTY_DROP_CLIP)


@dataclass(frozen=True)
class RewardParams:
    """The env's reward arguments (validated by :class:`envs.config.EnvConfig`)."""

    uncertainty_gain: float = 0.1
    step_cost: float = 0.01
    success_bonus: float = 1.0


RewardFn = Callable[[StepOutcome, RewardParams], tuple[np.ndarray, np.ndarray]]

REWARDS: dict[str, RewardFn] = {}


def register_reward(name: str, fn: RewardFn | None = None, *, replace: bool = False):
    """Register ``fn`` under ``name`` (usable as a decorator). ``ValueError`` if taken (unless ``replace``)."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"reward name must be an identifier, got {name!r}")

    def add(f: RewardFn) -> RewardFn:
        if name in REWARDS and not replace:
            raise ValueError(f"reward {name!r} is already registered; pass replace=True to override it")
        REWARDS[name] = f
        return f

    return add if fn is None else add(fn)


def get_reward(name: str) -> RewardFn:
    """The registered reward ``name``; ``ValueError`` listing the registered names otherwise."""
    try:
        return REWARDS[name]
    except (KeyError, TypeError):
        raise ValueError(f"reward must be one of {sorted(REWARDS)}, got {name!r}") from None


@register_reward("confident_correct")
def confident_correct(step: StepOutcome, params: RewardParams) -> tuple[np.ndarray, np.ndarray]:
    """Become more certain; a bonus (and the end) for a confident, correct estimate."""
    reward = params.uncertainty_gain * step.uncertainty_drop - params.step_cost
    return reward + params.success_bonus * step.success, step.success.copy()


@register_reward("uncertainty")
def uncertainty(step: StepOutcome, params: RewardParams) -> tuple[np.ndarray, np.ndarray]:
    """Become more certain (observation only: no ground truth); never terminates."""
    return params.uncertainty_gain * step.uncertainty_drop - params.step_cost, np.zeros(step.size, dtype=bool)


@register_reward("confident")
def confident(step: StepOutcome, params: RewardParams) -> tuple[np.ndarray, np.ndarray]:
    """Become more certain; a bonus (and the end) once as certain as on the map (no ground truth)."""
    done = np.asarray(step.info["confident"], dtype=bool).reshape(step.size)
    reward = params.uncertainty_gain * step.uncertainty_drop - params.step_cost
    return reward + params.success_bonus * done, done.copy()


@register_reward("error")
def error(step: StepOutcome, params: RewardParams) -> tuple[np.ndarray, np.ndarray]:
    """Minus the point estimate's translation error (m); a bonus (and the end) on success."""
    reward = -np.asarray(step.info["t_err_m"], dtype=np.float64) - params.step_cost
    return reward + params.success_bonus * step.success, step.success.copy()
