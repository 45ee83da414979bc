"""``CVAEReloc-v0``: active relocalization with a CVAE pose regressor and its epistemic score."""

from __future__ import annotations

import collections
import logging
import math
import numbers
import os
from importlib import resources
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

logger = logging.getLogger(__name__)

__all__ = ["CVAERelocEnv", "BUNDLED_CHECKPOINT", "bundled_checkpoint_path", "REWARD_VARIANTS", "ACTION_MEANINGS"]

BUNDLED_CHECKPOINT = "corridor_cvae.pt"
REWARD_VARIANTS = ("confident_correct", "uncertainty", "error")
ACTION_MEANINGS = (
    "forward",
    "backward",
    "strafe_left",
    "strafe_right",
    "turn_left",
    "turn_right",
    "look_up",
    "look_down",
)
UNCERTAINTY_BOUNDS = (-1.0e3, 1.0e5)
START_MODES = ("ood", "mapped", "random")


def _after_fork_in_child() -> None:
    """A forked worker (AsyncVectorEnv's default 'fork' context on Linux) inherits torch's OpenMP
    thread pool in a broken state: its first parallel kernel can deadlock. Use one intra-op thread
    in forked children (each worker is one process per core anyway)."""
    torch.set_num_threads(1)


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


def bundled_checkpoint_path() -> Path:
    """Path of the trained model shipped in the package (``envs/assets/``)."""
    return Path(str(resources.files("envs") / "assets" / BUNDLED_CHECKPOINT))


def _yaw_pitch_roll(world_from_cam: np.ndarray) -> tuple[float, float, float]:
    """Inverse of synth_scenes.pose_from_xyz_yaw_pitch: R = Ry(yaw) Rx(pitch) Rz(roll)."""
    from scipy.spatial.transform import Rotation

    yaw, pitch, roll = Rotation.from_matrix(world_from_cam[:3, :3]).as_euler("YXZ")
    return float(yaw), float(pitch), float(roll)


class CVAERelocEnv(gym.Env):
    """
    ## Description

    The agent is a camera in a procedural scene with repetitive structure (``synth_scenes``: a
    corridor of identical columns and doors by default). Every step the environment renders the
    image at the true camera pose, runs a trained CVAE pose regressor (Zangeneh et al., 2025) on
    it and returns what a relocalization system would know: ``N`` pose samples from p(y | x) and
    the **epistemic uncertainty** -score(x), where score(x) is the mean importance-sampled log
    marginal likelihood of the model's own samples (``M`` importance samples each). Uncertainty
    is expected to rise away from the mapped (training) trajectory; the agent's task is to move
    to where localization is confident and correct.

    Out of the box it uses the default corridor and the trained model bundled in the package
    (``envs/assets/corridor_cvae.pt``, rebuilt by ``examples/train_bundled_model.py``, which
    records the config and seeds in ``corridor_cvae.json`` next to it).

    ## Action Space

    ``Discrete(8)`` by default:

    | action | meaning |
    |---|---|
    | 0 | move forward (horizontal heading) by ``move_step`` m |
    | 1 | move backward |
    | 2 | strafe left |
    | 3 | strafe right |
    | 4 | turn left (yaw + ``turn_step``) |
    | 5 | turn right |
    | 6 | look up (pitch + ``pitch_step``) |
    | 7 | look down |

    With ``continuous=True``: ``Box(-1, 1, (4,), float32)`` = (forward, strafe right, turn left,
    look up), each scaled by its step size. A move into scene geometry is refused: the camera stays
    where it was and ``info["collision"]`` is True (the camera never leaves free space).

    ## Observation Space

    A flat ``Dict`` with finite bounds (ground truth is never in the observation):

    | key | shape | dtype | meaning |
    |---|---|---|---|
    | ``pose_samples`` | (N, 7) | float32 | N CVAE samples: camera centre x, y, z (m, clipped to the scene box ± 1 m) and quaternion qw, qx, qy, qz (camera-to-world, qw >= 0) |
    | ``uncertainty`` | (1,) | float32 | -epistemic score (nats; higher = less certain), clipped to [-1e3, 1e5] |
    | ``sample_spread`` | (2,) | float32 | RMS distance of the samples' centres to their mean (m), mean rotation angle to the medoid sample (deg) |
    | ``image`` | (H, W, 3) | uint8 | the rendered view (only with ``include_image=True``) |
    | ``uncertainty_smoothed`` | (1,) | float32 | exponential moving average of ``uncertainty`` over the episode (only with ``uncertainty_ema > 0``; temporal filtering, beyond the paper) |
    | ``uncertainty_sequence`` | (1,) | float32 | sequence uncertainty over the last ``uncertainty_window`` frames (only with ``uncertainty_window >= 2``; see below) |

    ``uncertainty_sequence`` [beyond the paper] is -(1/N) sum_i (1/|W|) sum_{tau in W} log p(y_hat_i
    delta_tau | x_tau): the current frame's samples y_hat_i are carried to each frame tau of the
    window W (this one and up to ``uncertainty_window - 1`` before it, in this episode) by the
    camera's relative motion delta_tau = cam_now_from_cam_tau (exact odometry from the simulator,
    as an IMU / visual odometry would give), and scored under that frame's image. It is the
    per-frame likelihood of the trajectory hypothesis "the camera is at y_hat_i now and moved as
    it did". Measured with the bundled model (``examples/temporal_filtering.py``): with the same
    moves on and off the map it ranks OOD starts *below* mapped ones (AUROC 0.00-0.44), so it
    tracks motion, not place; use ``uncertainty_smoothed`` as the temporal OOD signal.

    ## Rewards

    ``reward="confident_correct"`` (default): ``uncertainty_gain * clip(U_prev - U, -10, 10) - step_cost``,
    plus ``success_bonus`` on success, where success = the point estimate (medoid of the samples) is
    within ``success_t_m`` / ``success_r_deg`` of the true pose **and** U is below
    ``confident_uncertainty`` (calibrated on the mapped trajectory; stored in the bundled model).
    ``"uncertainty"``: only the uncertainty term and the step cost (no ground truth used).
    ``"error"``: -(translation error in m of the point estimate) - step_cost, bonus on success.

    ## Starting State

    ``reset(seed=, options=)``; ``options`` may hold ``"start"``: ``"ood"`` (default: a random
    OOD family among lateral, height, yaw, pitch at a random non-zero level), ``"mapped"`` (a
    random pose of the mapped trajectory, jittered), ``"random"`` (uniform in free space, random
    heading); or ``"ood_family"`` + ``"level"`` for a controlled start; or ``"world_from_cam"``: an
    explicit 4x4 pose. ``"light_scale"`` in (0, 1] dims the scene for the episode.

    ## Episode End

    ``terminated`` on success (not for ``reward="uncertainty"``); truncated by the ``TimeLimit``
    wrapper after ``max_episode_steps`` (100 as registered).

    ## Info

    ``world_from_cam`` (4, 4) true pose; ``t_err_m`` / ``r_err_deg`` of the point estimate;
    ``closest_t_err_m`` / ``closest_r_err_deg`` of the closest sample; ``distance_to_map_m`` /
    ``distance_to_map_deg`` (to the nearest mapped pose); ``epistemic_score``; ``collision``;
    ``success``; ``light_scale``.

    ## Arguments

    ``gym.make("CVAEReloc-v0", scene_family="corridor", scene_params=None, scene_seed=0,
    lighting="default", checkpoint=None, n_samples=32, m_samples=32, image_size=None,
    include_image=False, continuous=False, reward="confident_correct", uncertainty_ema=0.0,
    uncertainty_window=0, render_mode=None, ...)``:
    ``checkpoint=None`` uses the bundled model (and its scene, unless ``scene_family`` /
    ``scene_params`` are given); ``image_size`` defaults to the model's input size.

    ## Version History

    * v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 8}

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        scene_family: str | None = None,
        scene_params: dict | None = None,
        scene_seed: int | None = None,
        lighting: str | None = None,
        checkpoint: str | Path | None = None,
        n_samples: int = 32,
        m_samples: int = 32,
        image_size: int | None = None,
        include_image: bool = False,
        continuous: bool = False,
        reward: str = "confident_correct",
        move_step: float = 0.25,
        turn_step_deg: float = 15.0,
        pitch_step_deg: float = 10.0,
        success_t_m: float = 0.5,
        success_r_deg: float = 10.0,
        confident_uncertainty: float | None = None,
        uncertainty_gain: float = 0.1,
        uncertainty_ema: float = 0.0,
        uncertainty_window: int = 0,
        step_cost: float = 0.01,
        success_bonus: float = 1.0,
        yfov_deg: float = 70.0,
        device: str = "cpu",
    ) -> None:
        from reloc.checkpoint import load_checkpoint, read_checkpoint

        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        if reward not in REWARD_VARIANTS:
            raise ValueError(f"reward must be one of {REWARD_VARIANTS}, got {reward!r}")
        for name, v in (("n_samples", n_samples), ("m_samples", m_samples)):
            if not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        self.render_mode = render_mode
        path = Path(checkpoint) if checkpoint is not None else bundled_checkpoint_path()
        blob = read_checkpoint(path)  # fails here, at construction, with a clear message
        self.model = load_checkpoint(path, map_location=device)
        if getattr(self.model, "kind", None) != "cvae":
            raise ValueError(f"{path} holds a {self.model.kind!r} model; CVAEReloc needs a CVAE checkpoint")
        meta = blob.get("meta", {}) or {}
        self.checkpoint_path = path
        scene_meta = meta.get("scene_config") or {}
        self.scene_family = scene_family or scene_meta.get("family", "corridor")
        if scene_params is None:
            scene_params = (
                scene_meta.get("params", {}) if self.scene_family == scene_meta.get("family", "corridor") else {}
            )
        self.scene_params = dict(scene_params)
        self.scene_seed = int(scene_seed if scene_seed is not None else scene_meta.get("seed", 0))
        self.lighting = lighting or scene_meta.get("lighting", "default")
        self.image_size = int(image_size or meta.get("image_size") or self.model.config.image_size)
        self.yfov_deg = float(meta.get("yfov_deg", yfov_deg))
        self.n_samples, self.m_samples = int(n_samples), int(m_samples)
        self.include_image = include_image
        self.continuous = continuous
        self.reward_variant = reward
        self.move_step = float(move_step)
        self.turn_step = math.radians(turn_step_deg)
        self.pitch_step = math.radians(pitch_step_deg)
        self.success_t_m, self.success_r_deg = float(success_t_m), float(success_r_deg)
        ref = meta.get("uncertainty_reference", {}) or {}
        self.confident_uncertainty = float(
            confident_uncertainty if confident_uncertainty is not None else ref.get("p90_mapped", math.inf)
        )
        self.uncertainty_gain, self.step_cost, self.success_bonus = uncertainty_gain, step_cost, success_bonus
        if not 0.0 <= uncertainty_ema < 1.0:
            raise ValueError(f"uncertainty_ema must be in [0, 1), got {uncertainty_ema}")
        self.uncertainty_ema = float(uncertainty_ema)
        self._smoothed: float | None = None
        if (
            isinstance(uncertainty_window, bool)
            or not isinstance(uncertainty_window, (int, np.integer))
            or uncertainty_window < 0
            or uncertainty_window == 1
        ):
            raise ValueError(f"uncertainty_window must be 0 (off) or an integer >= 2, got {uncertainty_window!r}")
        self.uncertainty_window = int(uncertainty_window)
        self._history: collections.deque = collections.deque(maxlen=max(1, self.uncertainty_window - 1))

        from synth_scenes import distance_to_trajectory, make_scene  # noqa: F401  (cheap: no GL here)

        self.scene = make_scene(self.scene_family, seed=self.scene_seed, lighting=self.lighting, **self.scene_params)
        self._mapped_reference = self.scene.reference_trajectory()
        mesh = self.scene.meshes["diffuse"]
        lo, hi = np.asarray(mesh.bounds[0]) - 1.0, np.asarray(mesh.bounds[1]) + 1.0
        self._t_lo, self._t_hi = lo.astype(np.float32), hi.astype(np.float32)

        N = self.n_samples
        sample_lo = np.concatenate([np.tile(self._t_lo, (N, 1)), np.tile([0.0, -1, -1, -1], (N, 1))], 1)
        sample_hi = np.concatenate([np.tile(self._t_hi, (N, 1)), np.ones((N, 4))], 1)
        obs = {
            "pose_samples": spaces.Box(sample_lo.astype(np.float32), sample_hi.astype(np.float32), dtype=np.float32),
            "uncertainty": spaces.Box(*UNCERTAINTY_BOUNDS, shape=(1,), dtype=np.float32),
            "sample_spread": spaces.Box(0.0, np.array([np.linalg.norm(hi - lo), 180.0], np.float32), dtype=np.float32),
        }
        if self.uncertainty_ema > 0:
            obs["uncertainty_smoothed"] = spaces.Box(*UNCERTAINTY_BOUNDS, shape=(1,), dtype=np.float32)
        if self.uncertainty_window >= 2:
            obs["uncertainty_sequence"] = spaces.Box(*UNCERTAINTY_BOUNDS, shape=(1,), dtype=np.float32)
        if include_image:
            obs["image"] = spaces.Box(0, 255, (self.image_size, self.image_size, 3), dtype=np.uint8)
        self.observation_space = spaces.Dict(obs)
        self.action_space = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32) if continuous else spaces.Discrete(8)

        self._renderer = None  # created lazily: AsyncVectorEnv builds throwaway envs in the parent
        self._torch_gen: torch.Generator | None = None
        self._pos = np.zeros(3)
        self._yaw = self._pitch = self._roll = 0.0
        self._light_scale = 1.0
        self._last: dict[str, Any] = {}
        self._prev_uncertainty = 0.0
        self._closed = False

    # ------------------------------------------------------------------------------------------
    # state <-> pose

    def _pose(self) -> np.ndarray:
        from synth_scenes import pose_from_xyz_yaw_pitch

        return pose_from_xyz_yaw_pitch(*self._pos, self._yaw, self._pitch, self._roll)

    def _set_pose(self, world_from_cam: np.ndarray) -> None:
        T = np.asarray(world_from_cam, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError(f"options['world_from_cam'] must be a finite (4, 4) pose, got shape {T.shape}")
        R = T[:3, :3]
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
            raise ValueError("options['world_from_cam'] rotation is not orthonormal with det +1")
        if not self.scene.free_space_contains(T[:3, 3]):
            raise ValueError(f"options['world_from_cam'] puts the camera at {T[:3, 3]} outside the free space")
        self._pos = T[:3, 3].copy()
        self._yaw, self._pitch, self._roll = _yaw_pitch_roll(T)

    # ------------------------------------------------------------------------------------------
    # observation

    def _render_view(self) -> np.ndarray:
        if self._renderer is None:
            from synth_scenes import get_renderer

            self._renderer = get_renderer(self.image_size, self.image_size, self.yfov_deg)
        return self._renderer.render(self.scene, self._pose(), light_scale=self._light_scale)

    def _observe(self) -> tuple[dict, dict]:
        from reloc.geometry import matrix_to_quaternion_wxyz, rotation_error_deg
        from reloc.model import medoid_pose
        from synth_scenes import distance_to_trajectory

        image = self._render_view()
        T = self._pose()
        with torch.no_grad():
            feats = self.model.features(image[None])
            score, samples, ll = self.model.epistemic_score(
                features=feats, n=self.n_samples, m=self.m_samples, generator=self._torch_gen, return_samples=True
            )
        seq_unc = self._sequence_uncertainty(feats, samples, ll, T) if self.uncertainty_window >= 2 else None
        samples = samples[0].double().cpu()
        score = float(score[0])
        uncertainty = float(np.clip(-score, *UNCERTAINTY_BOUNDS)) if math.isfinite(score) else UNCERTAINTY_BOUNDS[1]
        point = medoid_pose(samples[None])[0]
        Tt = torch.as_tensor(T)
        t_err = float((point[:3, 3] - Tt[:3, 3]).norm())
        r_err = float(rotation_error_deg(point, Tt))
        s_t = (samples[:, :3, 3] - Tt[:3, 3]).norm(dim=-1)
        s_r = rotation_error_deg(samples, Tt.expand_as(samples))
        centres = samples[:, :3, 3]
        spread_t = float(((centres - centres.mean(0)) ** 2).sum(-1).mean().sqrt())
        spread_r = float(rotation_error_deg(samples, point.expand_as(samples)).mean())
        quat = matrix_to_quaternion_wxyz(samples[:, :3, :3])
        pose_samples = (
            torch.cat(
                [centres.clamp(torch.as_tensor(self._t_lo).double(), torch.as_tensor(self._t_hi).double()), quat], -1
            )
            .numpy()
            .astype(np.float32)
        )
        d_m, d_deg = distance_to_trajectory(T[None], self._mapped_reference)
        obs = {
            "pose_samples": pose_samples,
            "uncertainty": np.array([uncertainty], dtype=np.float32),
            "sample_spread": np.clip(
                np.array([spread_t, spread_r], np.float32), 0, self.observation_space["sample_spread"].high
            ),
        }
        if self.include_image:
            obs["image"] = image
        # temporal filtering [beyond the paper]: exponential moving average of the uncertainty along
        # the episode's trajectory (reset() restarts it)
        a = self.uncertainty_ema
        self._smoothed = (
            uncertainty if (self._smoothed is None or a == 0) else a * self._smoothed + (1 - a) * uncertainty
        )
        if a > 0:
            obs["uncertainty_smoothed"] = np.array([self._smoothed], dtype=np.float32)
        if seq_unc is not None:
            obs["uncertainty_sequence"] = np.array([seq_unc], dtype=np.float32)
        info = {
            "world_from_cam": T.copy(),
            "t_err_m": t_err,
            "r_err_deg": r_err,
            "closest_t_err_m": float(s_t.min()),
            "closest_r_err_deg": float(s_r.min()),
            "distance_to_map_m": float(d_m[0]),
            "distance_to_map_deg": float(d_deg[0]),
            "epistemic_score": score,
            "uncertainty": uncertainty,
            "uncertainty_smoothed": float(self._smoothed),
            "uncertainty_sequence": seq_unc,
            "light_scale": self._light_scale,
        }
        self._last = {"image": image, "samples": samples.numpy(), "log_lik": ll[0].cpu().numpy(), "info": info}
        return obs, info

    @torch.no_grad()
    def _sequence_uncertainty(
        self, feats: torch.Tensor, samples: torch.Tensor, ll: torch.Tensor, T: np.ndarray
    ) -> float:
        """Sequence uncertainty (see the class docstring); remembers this frame for the next ones.

        feats (1, F), samples (1, N, 4, 4) and their log-likelihoods ll (1, N) under this frame, T the
        true pose (only its motion relative to the window's earlier frames is used)."""
        terms = [ll[0].double()]
        for f_tau, T_tau in self._history:
            delta = torch.as_tensor(np.linalg.inv(T) @ T_tau, dtype=samples.dtype, device=samples.device)
            carried = samples @ delta  # world_from_cam_tau hypotheses: y_hat_i cam_now_from_cam_tau
            terms.append(
                self.model.log_likelihood(carried, m=self.m_samples, features=f_tau, generator=self._torch_gen)[
                    0
                ].double()
            )
        self._history.append((feats, T.copy()))
        score = float(torch.stack(terms).mean())
        return float(np.clip(-score, *UNCERTAINTY_BOUNDS)) if math.isfinite(score) else UNCERTAINTY_BOUNDS[1]

    def _success(self, info: dict) -> bool:
        return (
            info["t_err_m"] < self.success_t_m
            and info["r_err_deg"] < self.success_r_deg
            and info["uncertainty"] < self.confident_uncertainty
        )

    # ------------------------------------------------------------------------------------------
    # Gymnasium API

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self._closed:
            raise RuntimeError("reset() called on a closed CVAERelocEnv")
        options = dict(options or {})
        self._smoothed = None
        self._history.clear()
        unknown = set(options) - {"start", "ood_family", "level", "world_from_cam", "light_scale"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}")
        rng = self.np_random
        # one torch generator per episode, seeded from the env's np_random: same seed -> same rollout
        self._torch_gen = torch.Generator(device=self.model.device).manual_seed(int(rng.integers(2**62)))
        light = options.get("light_scale", 1.0)
        if (
            isinstance(light, (bool, np.bool_))
            or not isinstance(light, (numbers.Real, np.ndarray))
            or np.ndim(light) != 0
            or not 0 < float(light) <= 1
        ):
            raise ValueError(f"options['light_scale'] must be in (0, 1], got {light!r}")
        self._light_scale = float(light)
        if "world_from_cam" in options:
            self._set_pose(options["world_from_cam"])
        else:
            start = options.get("start", "ood" if "ood_family" not in options else "ood")
            if start not in START_MODES:
                raise ValueError(f"options['start'] must be one of {START_MODES}, got {start!r}")
            if start == "mapped":
                T = self.scene.test_poses(1, rng)[0]
            elif start == "random":
                lo, hi = self.scene._free_box()
                for _ in range(1000):
                    p = rng.uniform(lo, hi)
                    if self.scene.free_space_contains(p):
                        break
                else:
                    raise RuntimeError("could not sample a free-space camera position in 1000 tries")
                ref = self._mapped_reference[int(rng.integers(len(self._mapped_reference)))]
                T = ref.copy()
                T[:3, 3] = p
                T[:3, :3] = _rot_y(float(rng.uniform(-math.pi, math.pi))) @ ref[:3, :3]
            else:
                family = options.get("ood_family")
                if family is None:
                    family = ("lateral", "height", "yaw", "pitch")[int(rng.integers(4))]
                if "level" in options:
                    level = float(options["level"])
                else:
                    levels = [lv for lv in self.scene.default_levels(family) if lv > 0]
                    level = float(levels[int(rng.integers(len(levels)))])
                if family == "light":
                    self._light_scale = self.scene.ood_light_scale(family, level)
                T = self.scene.ood_poses(family, level, 1, rng)[0]
            self._set_pose(T)
        obs, info = self._observe()
        info["collision"] = False
        info["success"] = self._success(info)
        self._prev_uncertainty = info["uncertainty"]
        return obs, info

    def _apply_action(self, action) -> bool:
        """Move the camera; returns True if the move was refused (collision)."""
        if self.continuous:
            a = np.asarray(action, dtype=np.float64)
            if a.shape != (4,):
                raise ValueError(f"continuous action must have shape (4,), got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"action contains NaN or inf: {a}")
            if np.any(np.abs(a) > 1 + 1e-6):
                raise ValueError(f"continuous action must lie in [-1, 1], got {a}")
            fwd, strafe, turn, look = a
        else:
            if isinstance(action, np.ndarray) and action.shape == ():
                action = action.item()
            if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
                raise ValueError(
                    f"discrete action must be an integer in [0, 8), got {action!r} ({type(action).__name__})"
                )
            if not 0 <= int(action) < 8:
                raise ValueError(f"discrete action must be in [0, 8), got {action}")
            fwd, strafe, turn, look = {
                0: (1, 0, 0, 0),
                1: (-1, 0, 0, 0),
                2: (0, -1, 0, 0),
                3: (0, 1, 0, 0),
                4: (0, 0, 1, 0),
                5: (0, 0, -1, 0),
                6: (0, 0, 0, 1),
                7: (0, 0, 0, -1),
            }[int(action)]
        self._yaw = (self._yaw + turn * self.turn_step + math.pi) % (2 * math.pi) - math.pi
        self._pitch = float(np.clip(self._pitch + look * self.pitch_step, -math.pi / 2, math.pi / 2))
        heading = _rot_y(self._yaw)
        forward, right = heading @ np.array([0.0, 0.0, -1.0]), heading @ np.array([1.0, 0.0, 0.0])
        new = self._pos + self.move_step * (fwd * forward + strafe * right)
        if (fwd or strafe) and not self.scene.free_space_contains(new):
            return True
        self._pos = new
        return False

    def step(self, action):
        if self._closed:
            raise RuntimeError("step() called on a closed CVAERelocEnv")
        if not self._last:
            raise RuntimeError("call reset() before step()")
        collision = self._apply_action(action)
        obs, info = self._observe()
        info["collision"] = collision
        success = self._success(info)
        info["success"] = success
        u = info["uncertainty"]
        du = float(np.clip(self._prev_uncertainty - u, -10.0, 10.0))
        self._prev_uncertainty = u
        if self.reward_variant == "error":
            reward = -info["t_err_m"] - self.step_cost
        else:
            reward = self.uncertainty_gain * du - self.step_cost
        terminated = False
        if self.reward_variant != "uncertainty" and success:
            reward += self.success_bonus
            terminated = True
        return obs, float(reward), terminated, False, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if not self._last:
            raise RuntimeError("call reset() before render()")
        from envs.rendering import compose_frame

        return compose_frame(self.scene, self._last, self._mapped_reference)

    def close(self) -> None:
        # The renderer is process-wide (pyrender's delete() tears down the shared EGL display),
        # so closing only drops this env's references; calling close() twice is harmless.
        self._renderer = None
        self._last = {}
        self._closed = True


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
