"""``CVAEReloc-v0``: active relocalization with a CVAE pose regressor and its epistemic score."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from .actions import ACTION_MEANINGS, KEYS_TO_ACTION, KEYS_TO_MOTION, check_action, short_repr
from .config import EnvConfig
from .core import RelocCore
from .human import HumanViewer
from .setup import BUNDLED_CHECKPOINT, bundled_checkpoint_path
from .starts import parse_reset_options

logger = logging.getLogger(__name__)

__all__ = ["CVAERelocEnv", "BUNDLED_CHECKPOINT", "bundled_checkpoint_path", "ACTION_MEANINGS", "make_config"]


def make_config(owner: str, kwargs: dict[str, Any]) -> EnvConfig:
    """:class:`EnvConfig` from constructor keyword arguments; ``TypeError`` naming unknown ones."""
    known = set(EnvConfig.__dataclass_fields__)
    unknown = sorted(set(kwargs) - known)
    if unknown:
        raise TypeError(f"{owner} got unknown arguments {unknown}; allowed: {sorted(known)}")
    return EnvConfig(**kwargs)


def check_seed(seed: Any, what: str = "seed") -> int | None:
    """A reset seed: None or an integer >= 0 (numpy integers too), as a Python int; ``ValueError``
    otherwise (Gymnasium's seeding would raise its own ``gymnasium.error.Error``)."""
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"{what} must be None or an integer >= 0, got {short_repr(seed)}")
    return int(seed)


def one_env(batch: dict[str, np.ndarray], i: int = 0) -> dict[str, Any]:
    """Entry ``i`` of batched entries: scalars as Python numbers, arrays as arrays."""
    return {key: (value[i].item() if value.ndim == 1 else value[i]) for key, value in batch.items()}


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

    ```python
    import gymnasium as gym
    import envs  # registers CVAEReloc-v0
    env = gym.make("CVAEReloc-v0", n_samples=32, m_samples=32)
    obs, info = env.reset(seed=0, options={"ood_family": "yaw", "level": 0.8})
    vec = gym.make_vec("CVAEReloc-v0", num_envs=32, vectorization_mode="vector_entry_point")  # batched
    ```

    ## Action Space

    ``Discrete(8)`` by default:

    | action | meaning | key (``play``) |
    |---|---|---|
    | 0 | move forward (horizontal heading) by ``move_step`` m | w |
    | 1 | move backward | s |
    | 2 | strafe left | a |
    | 3 | strafe right | d |
    | 4 | turn left (yaw + ``turn_step_deg``) | q |
    | 5 | turn right | e |
    | 6 | look up (pitch + ``pitch_step_deg``, clipped to +-90 deg) | r |
    | 7 | look down | f |

    With ``continuous=True``: ``Box(-1, 1, (4,), float32)`` = (forward, strafe right, turn left,
    look up), each scaled by its step size (the zero action keeps the camera still). A move into
    scene geometry is refused: the camera stays where it was and ``info["collision"]`` is True (the
    camera never leaves free space). Bad actions (out of range, NaN, complex, wrong shape) raise
    ``ValueError``.

    ## Observation Space

    A flat ``Dict`` with finite bounds (ground truth is never in the observation):

    | key | shape | dtype | meaning |
    |---|---|---|---|
    | ``pose_samples`` | (N, 7) | float32 | N CVAE samples: camera centre x, y, z (m, clipped to the scene box +- 1 m) and quaternion qw, qx, qy, qz (camera-to-world, qw >= 0) |
    | ``uncertainty`` | (1,) | float32 | U = symlog(u) = sign(u) log(1 + abs(u)) of the raw uncertainty u of the ``uncertainty=`` source (default: -epistemic score, nats; higher = less certain); inside [-710, 710] for every finite u, 710 for a non-finite one |
    | ``sample_spread`` | (2,) | float32 | RMS distance of the samples' centres to their mean (m), mean rotation angle to the medoid sample (deg) |
    | ``uncertainty_change`` | (1,) | float32 | U_t - U_(t-1), 0 at an episode's first view (only with ``observe_change=True``: what a memoryless policy needs to tell which way the uncertainty falls) |
    | ``image`` | (H, W, 3) | uint8 | the rendered view (only with ``include_image=True``) |

    Temporal filtering [beyond the paper] is a wrapper: :class:`envs.wrappers.UncertaintyEMA` adds
    ``uncertainty_smoothed``, the exponential moving average of ``uncertainty`` over the episode
    (``envs.wrappers.VectorUncertaintyEMA`` for vector envs). (The earlier "sequence uncertainty",
    the samples carried through a window of frames by the odometry, is gone: measured with the bundled
    model it ranked OOD starts *below* mapped ones, AUROC 0.00-0.44; it tracked motion, not place.)

    ## Rewards

    ``reward=`` names a function of :data:`envs.rewards.REWARDS` (``register_reward`` adds one):
    ``"confident_correct"`` (default): ``uncertainty_gain * clip(U_prev - U, -10, 10) - step_cost``,
    plus ``success_bonus`` on success, where success = the point estimate (medoid of the samples) is
    within ``success_t_m`` / ``success_r_deg`` of the true pose **and** the raw u is below
    ``confident_uncertainty`` (calibrated on the mapped trajectory: stored in the bundled model for the
    score; for another source its 90th percentile on 64 held-out mapped views, computed at the first
    step). Left at ``None``, the two error thresholds are derived the same way: the ``success_quantile``
    (0.9) of the checkpoint's own point-estimate errors on those 64 mapped views
    (:attr:`envs.core.RelocCore.success_thresholds`), so success asks for the accuracy the model has on
    the map. (The bundled corridor repeats every 2 m and has no landmarks: its mapped errors are metres,
    so success there means "as certain and as accurate as on the map", not centimetre relocalization.) U is
    the observed, symlog-transformed uncertainty, so the reward's drop U_prev - U is graded off the map
    too (the raw score spans -10 to 1e10 nats; a drop of the raw value was clipped to +-10 almost always).
    ``"uncertainty"``: only the uncertainty term and the step cost (no ground truth used).
    ``"confident"``: the uncertainty term and the step cost, plus ``success_bonus`` and the end of the
    episode when the raw u falls below ``confident_uncertainty`` (no ground truth used: the agent stops
    when the model is as certain as on the map; whether it is then right is what success measures).
    ``"error"``: -(translation error in m of the point estimate) - step_cost, bonus on success.

    ## Starting State

    ``reset(seed=, options=)``; ``options`` may hold ``"start"`` (default: the ``start`` argument, itself
    ``"ood"`` by default; autoresets of vector envs use it too): ``"ood"`` (a random OOD
    family of ``start_families``, by default the ``offset`` families the actions can undo
    (:data:`envs.starts.DEFAULT_START_FAMILIES`: lateral, yaw, pitch; no action moves the camera
    vertically, so ``height`` is not among them) at a random non-zero level of the scene's default levels), ``"mapped"`` (a random pose of the mapped
    trajectory, jittered), ``"random"`` (uniform in free space, random heading); or ``"ood_family"``
    (any registered family: also ``light`` and ``unseen``) + ``"level"`` for a controlled start; or
    ``"world_from_cam"``: an explicit rigid 4x4 pose in free space. ``"light_scale"`` in (0, 1] dims
    the scene for the episode. See :mod:`envs.starts`.

    ## Episode End

    ``terminated`` on success (not for ``reward="uncertainty"``; for ``reward="confident"`` when the
    model is confident); truncated by the ``TimeLimit``
    wrapper after ``max_episode_steps`` (100 as registered).

    ## Info

    ``world_from_cam`` (4, 4) true pose; ``t_err_m`` / ``r_err_deg`` of the point estimate;
    ``closest_t_err_m`` / ``closest_r_err_deg`` of the closest sample; ``distance_to_map_m`` /
    ``distance_to_map_deg`` (to the nearest mapped pose); ``epistemic_score`` (the paper's score; NaN
    with ``uncertainty="cycle"``, which does not compute it); ``uncertainty`` (U, as observed);
    ``uncertainty_raw`` (u, untransformed); ``light_scale``; ``collision``; ``confident`` (u below
    ``confident_uncertainty``); ``success``.

    ## Rendering

    ``render_mode="rgb_array"``: ``render()`` returns a (256, 512, 3) uint8 frame (``envs.rendering``):
    left, the camera view (nearest-neighbour scaled to 256 x 256); right, a 256 x 256 top-down map of
    the mapped region (x right, z down) with the scene outline (grey), the mapped trajectory (green),
    the true camera (white arrow) and the N pose samples (dots with heading ticks) coloured cyan
    (most likely) -> magenta (least likely) by the rank of their log-likelihood, and two text lines:
    uncertainty, distance to the map, point and closest-sample errors. ``render_mode="human"`` shows
    the same frame in a pygame window (``pip install "cvae-reloc[human]"``), opened at the first render;
    without a screen it is drawn with SDL's dummy driver and not shown (:mod:`envs.human`), so that
    ``gymnasium.utils.env_checker.check_env`` passes on a headless machine; ``gymnasium.utils.play``
    teleoperates it (``get_keys_to_action()``, ``examples/teleop.py``); ``RecordVideo`` writes it to
    mp4 (``pip install "cvae-reloc[video]"``).

    ## Arguments

    ``gym.make("CVAEReloc-v0", scene_family=None, scene_params=None, scene_seed=None,
    lighting=None, checkpoint=None, n_samples=32, m_samples=32, image_size=None,
    include_image=False, continuous=False, reward="confident_correct", start="ood",
    start_families=None, move_step=0.25, turn_step_deg=5.0, pitch_step_deg=5.0, success_t_m=None, success_r_deg=None,
    success_quantile=0.9,
    confident_uncertainty=None, uncertainty_gain=0.1, step_cost=0.01, success_bonus=1.0,
    yfov_deg=None, device="cpu", torch_threads=None, inference_threads=None, inference_processes=None,
    fuse_backbone=True,
    render_backend="lean", uncertainty="score", observe_change=False, render_mode=None)``, checked by
    :class:`envs.config.EnvConfig` (``ValueError`` naming the argument and the allowed values):

    * ``checkpoint=None`` uses the bundled model; ``None`` scene arguments take the checkpoint's
      scene (its ``scene_params`` only when ``scene_family`` is the checkpoint's).
    * ``start_families``: the OOD families (names of ``synth_scenes.OOD_FAMILIES``, e.g. ``("yaw",
      "lateral")``) that a ``"ood"`` start draws from, at resets and autoresets (``None``: the offset ones).
    * ``image_size``: the rendered view's side in pixels (default: the model's input size; other
      sizes are resized to it by the model's preprocessing).
    * ``yfov_deg``: the camera's vertical field of view; it must equal the one the checkpoint was
      trained with (``None`` takes it): a different one is refused, not silently replaced.
    * ``device``: ``"cpu"``, ``"cuda"``, ``"cuda:N"`` or ``"auto"`` for the CVAE (rendering uses the GL
      device: on NVIDIA EGL pick it with ``EGL_DEVICE_ID``).
    * ``torch_threads``: torch intra-op threads of the process (``None``: 1 in an ``AsyncVectorEnv``
      worker, otherwise unchanged).
    * ``inference_threads``: for the batched vector env on CPU, split the K cameras into this many
      chunks whose backbone and scoring run concurrently, one intra-op thread each; it sets the
      process's torch threads to 1 (``None``/1: one batch, ``torch_threads`` threads).
    * ``inference_processes``: the same split, with the chunks but the last in spawned worker processes
      that render their own views (:mod:`envs.workers`; the numbers are those of ``inference_threads``
      with as many chunks, bit for bit). No interpreter lock and no serial rendering between the chunks,
      for a few seconds of start-up at the first step; a script that uses it needs the
      ``if __name__ == "__main__":`` guard. Not inside an ``AsyncVectorEnv`` worker (a daemonic process).
      On 2 cores ``inference_processes=2`` was the fastest setting in most runs of
      ``examples/bench_env.py``, about 5 % above ``inference_threads=2`` (envs/README.md, "Threads").
    * ``fuse_backbone``: run the model's frozen backbone as its inference twin
      (:meth:`reloc.posemodel.PoseModel.fuse_backbone`: BatchNorm folded into the convolutions, "same"
      padding without a padded copy, on a CPU the high-resolution layers in blocks of images; the same
      features up to float rounding, about 4e-6 relative, checked when the env loads); ``False``
      runs it as trained.
    * ``render_backend``: ``"lean"`` (default, synth_scenes' fast renderer) or ``"pyrender"`` (its PBR
      path; other pixels, so use it with a model trained on it).
    * ``uncertainty``: the raw uncertainty u (:data:`envs.observation.UNCERTAINTY_SOURCES`): ``"score"``
      (default: -score, the paper's), ``"cycle"`` (the metres between a sample and the decoded posterior
      mean of its encoding: encoder-decoder agreement in 2 N decoder rows instead of N M), ``"gap"``
      (exact log-likelihood - score, nats) or ``"exact"`` (-exact log-likelihood by quadrature, nats;
      ``gap`` and ``exact`` cost about 100x the score). ``docs/results/env/`` holds how each grades
      with distance from the map.

    ## Determinism

    The same seed gives byte-identical observations, rewards and infos, across env instances and
    processes (``nondeterministic=False`` in the registration; ``tests/envs/test_determinism.py``).

    ## Version History

    * v0: initial version. This revision: batched vector env (``vector_entry_point``), rewards by
      name, temporal filtering as wrappers, ``render_mode="human"``, stricter argument checks,
      ``start_families``; the observed uncertainty is symlog(u) instead of u clipped to [-1e3, 1e5]
      (``info["uncertainty_raw"]`` keeps u), and ``uncertainty=`` picks its source.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 8}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        if render_mode is not None and (
            not isinstance(render_mode, str) or render_mode not in self.metadata["render_modes"]
        ):
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, got {short_repr(render_mode)}"
            )
        self.render_mode = render_mode
        self.config = make_config(type(self).__name__, kwargs)
        self._core = RelocCore(self.config, num_envs=1)
        self.observation_space = self._core.observation_space
        self.action_space = self._core.action_space
        self._viewer: HumanViewer | None = None
        self._ready = False  # True after a successful reset()
        self._reset_failed = False
        self._closed = False

    # ------------------------------------------------------------------------------------------
    # what the env runs (read-only views of the core)

    @property
    def scene(self):
        return self._core.scene

    @property
    def model(self):
        return self._core.model

    @property
    def checkpoint_path(self) -> Path:
        return self._core.setup.checkpoint_path

    @property
    def setup(self):
        """The resolved settings (:class:`envs.setup.Setup`): scene, image size, field of view, device."""
        return self._core.setup

    @property
    def core(self) -> RelocCore:
        return self._core

    @property
    def torch_threads(self) -> int:
        """torch's intra-op threads in this env's process (1 in an ``AsyncVectorEnv`` worker by default)."""
        return self._core.torch_threads

    # ------------------------------------------------------------------------------------------
    # Gymnasium API

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if self._closed:
            raise RuntimeError("reset() called on a closed CVAERelocEnv")
        super().reset(seed=check_seed(seed))
        self._ready, self._reset_failed = False, True
        spec = parse_reset_options(options, self._core.scene, self.config.start, self.config.start_families)
        self._core.start(0, spec, self.np_random)
        obs, info = self._core.observe(np.array([0]))
        info["collision"] = np.zeros(1, dtype=bool)
        self._core.begin_episode(np.array([0]), info)
        self._ready, self._reset_failed = True, False
        if self.render_mode == "human":
            self.render()
        return one_env(obs), one_env(info)

    def step(self, action):
        if self._closed:
            raise RuntimeError("step() called on a closed CVAERelocEnv")
        if not self._ready:
            if self._reset_failed:
                raise RuntimeError("the last reset() failed (see its error); call reset() again before step()")
            raise RuntimeError("call reset() before step()")
        motion = check_action(action, self.config.continuous)
        idx = np.array([0])
        collision = self._core.move(idx, motion[None])
        obs, info = self._core.observe(idx)
        info["collision"] = collision
        reward, terminated = self._core.reward(idx, info)
        if self.render_mode == "human":
            self.render()
        return one_env(obs), float(reward[0]), bool(terminated[0]), False, one_env(info)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: pass render_mode='rgb_array' or 'human' to gym.make")
            return None
        if self._closed:
            raise RuntimeError("render() after close(): the env is closed; make a new one")
        if not self._ready:
            raise RuntimeError("call reset() before render()")
        frame = self._core.frame(0)
        if self.render_mode == "rgb_array":
            return frame
        if self._viewer is None:
            self._viewer = HumanViewer(self.metadata["render_fps"])
        self._viewer.show(frame)
        return None

    def get_keys_to_action(self) -> dict[str, Any]:
        """Keys for ``gymnasium.utils.play``: WASD move, Q/E turn, R/F look (continuous: with a no-op)."""
        return dict(KEYS_TO_MOTION if self.config.continuous else KEYS_TO_ACTION)

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        self._core.close()
        self._ready = False
        self._closed = True
