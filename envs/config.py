"""The validated constructor arguments of ``CVAEReloc-v0`` (single and vector env alike).

:class:`EnvConfig` is frozen and checks every field in ``__post_init__``: a bad value raises
``ValueError`` with one line naming the argument, what it got and what is allowed. Values that
come from the checkpoint when left at ``None`` (scene, image size, field of view, the "confident"
uncertainty) are resolved by :func:`envs.setup.load_setup`.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass, replace
from typing import Any

from synth_scenes.render import BACKENDS as RENDER_BACKENDS

from .actions import short_repr
from .observation import UNCERTAINTY_SOURCES
from .rewards import REWARDS
from .starts import START_MODES, check_start_families

__all__ = ["EnvConfig", "MAX_SAMPLES", "IMAGE_SIZE_RANGE"]

MAX_SAMPLES = 4096
IMAGE_SIZE_RANGE = (16, 1024)


def _is_int(v: Any) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _is_real(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _int_in(name: str, v: Any, lo: int, hi: int) -> int:
    if not _is_int(v) or not lo <= int(v) <= hi:
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {short_repr(v)}")
    return int(v)


def _real(name: str, v: Any, *, lo: float = -math.inf, hi: float = math.inf, lo_open: bool = False) -> float:
    """A finite real in [lo, hi] (or (lo, hi] with ``lo_open``)."""
    ok = _is_real(v) and math.isfinite(float(v)) and (float(v) > lo if lo_open else float(v) >= lo) and float(v) <= hi
    if not ok:
        left = "(" if lo_open else "["
        raise ValueError(f"{name} must be a finite number in {left}{lo:g}, {hi:g}], got {short_repr(v)}")
    return float(v)


def _flag(name: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise ValueError(f"{name} must be True or False, got {short_repr(v)}")
    return v


@dataclass(frozen=True)
class EnvConfig:
    """Arguments of ``gym.make("CVAEReloc-v0", ...)`` (see the env docstring for their meaning)."""

    scene_family: str | None = None
    scene_params: Mapping[str, Any] | None = None
    scene_seed: int | None = None
    lighting: str | None = None
    checkpoint: str | os.PathLike | None = None
    n_samples: int = 32
    m_samples: int = 32
    image_size: int | None = None
    include_image: bool = False
    continuous: bool = False
    reward: str = "confident_correct"
    start: str = "ood"
    start_families: tuple[str, ...] | None = None
    move_step: float = 0.25
    turn_step_deg: float = 5.0
    pitch_step_deg: float = 5.0
    success_t_m: float | None = None
    success_r_deg: float | None = None
    success_quantile: float = 0.9
    confident_uncertainty: float | None = None
    uncertainty_gain: float = 0.1
    step_cost: float = 0.01
    success_bonus: float = 1.0
    yfov_deg: float | None = None
    device: str = "cpu"
    torch_threads: int | None = None
    inference_threads: int | None = None
    inference_processes: int | None = None
    fuse_backbone: bool = True
    render_backend: str = "lean"
    uncertainty: str = "score"
    observe_change: bool = False

    def __post_init__(self) -> None:
        s = object.__setattr__
        if self.scene_family is not None and not isinstance(self.scene_family, str):
            raise ValueError(f"scene_family must be a scene family name or None, got {short_repr(self.scene_family)}")
        if self.scene_params is not None:
            if not isinstance(self.scene_params, Mapping):
                raise ValueError(
                    f"scene_params must be a dict of scene parameters or None, got {short_repr(self.scene_params)}"
                )
            s(self, "scene_params", dict(self.scene_params))
        if self.scene_seed is not None:
            s(self, "scene_seed", _int_in("scene_seed", self.scene_seed, 0, 2**31 - 1))
        if self.lighting is not None and not isinstance(self.lighting, str):
            raise ValueError(f"lighting must be a lighting preset name or None, got {short_repr(self.lighting)}")
        if self.checkpoint is not None and not isinstance(self.checkpoint, (str, os.PathLike)):
            raise ValueError(
                f"checkpoint must be a path or None (the bundled model), got {short_repr(self.checkpoint)}"
            )
        s(self, "n_samples", _int_in("n_samples", self.n_samples, 1, MAX_SAMPLES))
        s(self, "m_samples", _int_in("m_samples", self.m_samples, 1, MAX_SAMPLES))
        if self.image_size is not None:
            s(self, "image_size", _int_in("image_size", self.image_size, *IMAGE_SIZE_RANGE))
        _flag("include_image", self.include_image)
        _flag("observe_change", self.observe_change)
        _flag("continuous", self.continuous)
        if not isinstance(self.uncertainty, str) or self.uncertainty not in UNCERTAINTY_SOURCES:
            raise ValueError(
                f"uncertainty must be one of {', '.join(UNCERTAINTY_SOURCES)} (the CVAE's score and its parts), "
                f"got {short_repr(self.uncertainty)}"
            )
        if not isinstance(self.reward, str) or self.reward not in REWARDS:  # a list is unhashable
            raise ValueError(f"reward must be one of {sorted(REWARDS)}, got {short_repr(self.reward)}")
        if not isinstance(self.start, str) or self.start not in START_MODES:
            raise ValueError(f"start must be one of {START_MODES}, got {short_repr(self.start)}")
        if self.start_families is not None:
            s(self, "start_families", check_start_families(self.start_families))
        s(self, "move_step", _real("move_step", self.move_step, lo=0.0, hi=10.0, lo_open=True))
        s(self, "turn_step_deg", _real("turn_step_deg", self.turn_step_deg, lo=0.0, hi=180.0, lo_open=True))
        s(self, "pitch_step_deg", _real("pitch_step_deg", self.pitch_step_deg, lo=0.0, hi=90.0, lo_open=True))
        if self.success_t_m is not None:
            s(self, "success_t_m", _real("success_t_m", self.success_t_m, lo=0.0, lo_open=True))
        if self.success_r_deg is not None:
            s(self, "success_r_deg", _real("success_r_deg", self.success_r_deg, lo=0.0, hi=180.0, lo_open=True))
        s(self, "success_quantile", _real("success_quantile", self.success_quantile, lo=0.0, hi=1.0, lo_open=True))
        if self.confident_uncertainty is not None:
            v = self.confident_uncertainty
            if not _is_real(v) or math.isnan(float(v)):
                raise ValueError(f"confident_uncertainty must be a number (nats) or None, got {short_repr(v)}")
            s(self, "confident_uncertainty", float(v))
        s(self, "uncertainty_gain", _real("uncertainty_gain", self.uncertainty_gain))
        s(self, "step_cost", _real("step_cost", self.step_cost, lo=0.0))
        s(self, "success_bonus", _real("success_bonus", self.success_bonus, lo=0.0))
        if self.yfov_deg is not None:
            s(self, "yfov_deg", _real("yfov_deg", self.yfov_deg, lo=0.0, hi=179.0, lo_open=True))
        if not isinstance(self.device, str):
            raise ValueError(f"device must be 'cpu', 'cuda', 'cuda:N' or 'auto', got {short_repr(self.device)}")
        if self.torch_threads is not None:
            s(self, "torch_threads", _int_in("torch_threads", self.torch_threads, 1, 1024))
        if self.inference_threads is not None:
            s(self, "inference_threads", _int_in("inference_threads", self.inference_threads, 1, 256))
            if self.inference_threads > 1 and self.torch_threads not in (None, 1):
                raise ValueError(
                    f"inference_threads={self.inference_threads} runs one torch intra-op thread per inference "
                    f"thread; torch_threads={self.torch_threads} would oversubscribe the cores (leave it unset or 1)"
                )
        if self.inference_processes is not None:
            s(self, "inference_processes", _int_in("inference_processes", self.inference_processes, 1, 256))
            if self.inference_processes > 1 and (self.inference_threads or 1) > 1:
                raise ValueError(
                    f"inference_processes={self.inference_processes} and inference_threads={self.inference_threads} "
                    "both split the batch into chunks: choose one"
                )
            if self.inference_processes > 1 and self.torch_threads not in (None, 1):
                raise ValueError(
                    f"inference_processes={self.inference_processes} runs one torch intra-op thread per process; "
                    f"torch_threads={self.torch_threads} would oversubscribe the cores (leave it unset or 1)"
                )
        _flag("fuse_backbone", self.fuse_backbone)
        if not isinstance(self.render_backend, str) or self.render_backend not in RENDER_BACKENDS:
            raise ValueError(
                f"render_backend must be one of {list(RENDER_BACKENDS)}, got {short_repr(self.render_backend)}"
            )

    def replace(self, **changes: Any) -> EnvConfig:
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["checkpoint"] = None if self.checkpoint is None else os.fspath(self.checkpoint)
        return d
