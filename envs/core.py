"""The batch-first core of ``CVAEReloc-v0``: K cameras in one scene, one renderer, one model.

Both the single env (K = 1) and the batched vector env run this code, so their numbers agree by
construction. A step of k cameras renders the k views in one call, runs the backbone once on the
(k, 3, H, W) batch and the CVAE's sampling and scoring once on the k images; every camera draws
from its own torch generator (a list of generators into the CVAE, see :mod:`reloc.rng`), seeded
from that camera's ``np_random`` at each reset, so camera i of a vector env equals a single env
seeded the same way (up to the rounding of batched kernels).

With ``inference_threads = W > 1`` (CPU only) the k cameras are split into W contiguous chunks whose
backbone, scoring and summary (:func:`envs.observation.summarize`) run concurrently, the first W - 1 in
the threads of a pool and the last in the calling thread, each with one torch intra-op thread (the
process is set to one), so that a process kept at one thread (the setting for shared cores) still uses
every core. The calling thread renders the chunks one after the other and hands each to its thread as
soon as its views exist, so rendering overlaps inference. ``examples/bench_env.py`` measures it against
one batch on the process's intra-op threads. A camera's draws come from its own generator and its views
do not depend on the others rendered with them, so a chunked step equals an unchunked one up to the
rounding of the batch size.

With ``inference_processes = P > 1`` (CPU only) the first P - 1 chunks go to spawned worker processes
(:mod:`envs.workers`) instead, each with its own model, scene and renderer and one intra-op thread, so
that rendering, too, runs in parallel and no chunk waits for Python's interpreter lock. The calling
process keeps every camera's state: a request carries the chunk's poses, light scales and the exact
states of its cameras' generators, and the answer carries the views, the results and the advanced
generator states, so a step equals the threaded step with the same chunks bit for bit. The workers start
at the first step with more than one camera (a few seconds: they import torch and load the checkpoint)
and check that they loaded the same weights.

State per camera: centre (3,), yaw / pitch / roll (rad), light scale, the previous uncertainty
(for the rewards) and the last frame (for ``render()``).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import numpy as np
import torch

from reloc.backbones import backbone_fingerprint
from synth_scenes import distance_to_trajectory, get_renderer, make_scene, pose_from_xyz_yaw_pitch
from synth_scenes.image_ood import RenderConditions, as_conditions

from .actions import CameraSteps, action_space, apply_motion
from .config import EnvConfig
from .observation import observation_space, observed_uncertainty, summarize
from .rendering import compose_frame
from .rewards import RewardParams, StepOutcome, get_reward
from .setup import configure_threads, load_setup
from .starts import Start, StartSpec, draw_start
from .workers import ProcessWorkers

logger = logging.getLogger(__name__)

__all__ = ["RelocCore", "PHASES", "CALIBRATION_VIEWS"]

PHASES = ("render", "backbone", "scoring")

CALIBRATION_VIEWS = 64
CALIBRATION_SEED = 20_261_224
"""Held-out mapped views (and the seed that draws them) on which the env calibrates, at the first need, what the
checkpoint does on the map: a non-default source's confident level and the derived success thresholds."""
"""The parts of a step that :attr:`RelocCore.timings` accumulates (seconds) when it is not None; the rest
of a step's wall time (actions, motion, pose errors, distances, Python) is whatever they leave."""


class _Chunk(NamedTuple):
    """What :meth:`RelocCore.infer_views` returns for k cameras."""

    images: np.ndarray  # (k, H, W, 3) uint8
    score: np.ndarray  # (k,) float64: the paper's score (NaN where the source does not compute it)
    raw: np.ndarray  # (k,) float64: the raw uncertainty of the env's source (envs.observation)
    samples: torch.Tensor  # (k, N, 4, 4)
    log_lik: torch.Tensor  # (k, N): per-sample log-likelihood (the "cycle" source: minus the cycle distance)
    obs: dict[str, np.ndarray]  # observation entries of envs.observation.summarize
    info: dict[str, np.ndarray]  # info entries of envs.observation.summarize
    seconds: dict[str, float]  # "render", "backbone", "scoring"


class _ChunkServer:
    """What an inference worker process runs: a core of its own for chunk requests (:mod:`envs.workers`).

    A request is ``(world_from_cam (k, 4, 4), light_scale (k,), generator states)``; the answer is the
    chunk (tensors as arrays) and the generators' states after the draws.
    """

    def __init__(self, cfg: EnvConfig) -> None:
        self.cfg = cfg.replace(inference_processes=None, inference_threads=None, torch_threads=1)
        self.core: RelocCore | None = None

    def setup(self) -> str:
        self.core = RelocCore(self.cfg, num_envs=1)
        return backbone_fingerprint(self.core.model)  # any module: all parameters and buffers

    def __call__(self, request: tuple) -> tuple:
        world_from_cam, light_scale, states = request
        generators = [_generator_from_state(state) for state in states]
        c = self.core.infer_views(world_from_cam, light_scale, generators)
        chunk = c._replace(samples=c.samples.numpy(), log_lik=c.log_lik.numpy())
        return chunk, [g.get_state().numpy() for g in generators]


def _generator_from_state(state: np.ndarray) -> torch.Generator:
    g = torch.Generator()
    g.set_state(torch.from_numpy(state))
    return g


class RelocCore:
    """State and step logic of ``num_envs`` cameras (see the module docstring)."""

    def __init__(self, cfg: EnvConfig, num_envs: int) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.inference_threads = W = cfg.inference_threads or 1
        self.inference_processes = P = cfg.inference_processes or 1
        self.chunks = max(W, P)
        # first: before any torch work in a worker; chunked inference runs one intra-op thread per chunk
        self.threads = configure_threads(1 if self.chunks > 1 else cfg.torch_threads)
        self.cfg = cfg
        self.num_envs = K = int(num_envs)
        self.setup = setup = load_setup(cfg)
        for name, n in (("inference_threads", W), ("inference_processes", P)):
            if n > 1 and setup.device.type != "cpu":
                raise ValueError(f"{name}={n} is a CPU option; the model runs on {setup.device}")
        self._pool: ThreadPoolExecutor | None = None  # created at the first chunked step
        self._workers: ProcessWorkers | None = None  # started at the first chunked step
        self._warned_threads = False
        self.model = setup.model
        self.scene = make_scene(
            setup.scene_family, seed=setup.scene_seed, lighting=setup.lighting, **setup.scene_params
        )
        self.mapped_reference = self.scene.reference_trajectory()
        mesh = self.scene.meshes["diffuse"]
        self.t_lo = (np.asarray(mesh.bounds[0]) - 1.0).astype(np.float32)
        self.t_hi = (np.asarray(mesh.bounds[1]) + 1.0).astype(np.float32)
        self.observation_space = observation_space(
            cfg.n_samples, self.t_lo, self.t_hi, setup.image_size if cfg.include_image else None, cfg.observe_change
        )
        self.action_space = action_space(cfg.continuous)
        self._spread_high = self.observation_space["sample_spread"].high
        self.steps = CameraSteps.from_degrees(cfg.move_step, cfg.turn_step_deg, cfg.pitch_step_deg)
        self.reward_fn = get_reward(cfg.reward)
        self.reward_params = RewardParams(cfg.uncertainty_gain, cfg.step_cost, cfg.success_bonus)
        self.position = np.zeros((K, 3))
        self.yaw, self.pitch, self.roll = np.zeros(K), np.zeros(K), np.zeros(K)
        self.light_scale = np.ones(K)
        self.conditions = np.array([RenderConditions()] * K, dtype=object)  # light scale + image effect per camera
        self.previous_uncertainty = np.zeros(K)
        self.generators: list[torch.Generator | None] = [None] * K
        self.observed = np.zeros(K, dtype=bool)
        S, N = setup.image_size, cfg.n_samples
        self._last_images = np.zeros((K, S, S, 3), np.uint8)
        self._last_samples = np.zeros((K, N, 4, 4))
        self._last_log_lik = np.zeros((K, N))
        self._last_info: dict[str, np.ndarray] = {}
        self._renderer = None  # created at the first frame: AsyncVectorEnv builds throwaway envs in the parent
        self.timings: dict[str, float] | None = None  # set to {} to accumulate the PHASES (benchmarks)
        self._calibration: dict[str, np.ndarray] | None = None  # mapped views' numbers, at the first need
        self.closed = False

    @property
    def torch_threads(self) -> int:
        """torch's intra-op threads in this process now."""
        return torch.get_num_threads()

    @property
    def worker_pids(self) -> tuple[int, ...]:
        """Process ids of the ``inference_processes`` workers (empty before they start)."""
        return () if self._workers is None else self._workers.pids

    # ------------------------------------------------------------------------------------------
    # camera state

    def world_from_cam(self, idx: Sequence[int] | np.ndarray) -> np.ndarray:
        """True poses (k, 4, 4) of cameras ``idx`` (R = Ry(yaw) Rx(pitch) Rz(roll))."""
        return np.stack(
            [pose_from_xyz_yaw_pitch(*self.position[i], self.yaw[i], self.pitch[i], self.roll[i]) for i in idx]
        )

    def start(self, i: int, spec: StartSpec, rng: np.random.Generator) -> None:
        """Place camera ``i`` for a new episode: seed its torch generator from ``rng``, then draw the start."""
        self.generators[i] = torch.Generator().manual_seed(int(rng.integers(2**62)))
        self.previous_uncertainty[i] = np.nan  # a new episode: no change to observe at its first view
        s: Start = draw_start(spec, self.scene, self.mapped_reference, rng)
        self.position[i], self.yaw[i], self.pitch[i], self.roll[i] = s.position, s.yaw, s.pitch, s.roll
        self.light_scale[i] = s.light_scale
        self.conditions[i] = s.conditions

    def move(self, idx: np.ndarray, motions: np.ndarray) -> np.ndarray:
        """Apply motions (k, 4) to cameras ``idx``. -> collision (k,) bool (a refused translation)."""
        pos, yaw, pitch, blocked = apply_motion(
            self.position[idx], self.yaw[idx], self.pitch[idx], motions, self.steps, self.scene.free_space_contains
        )
        self.position[idx], self.yaw[idx], self.pitch[idx] = pos, yaw, pitch
        return blocked

    # ------------------------------------------------------------------------------------------
    # observation

    @property
    def renderer(self):
        if self._renderer is None:
            S = self.setup.image_size
            self._renderer = get_renderer(S, S, self.setup.yfov_deg, backend=self.cfg.render_backend)
        return self._renderer

    @torch.no_grad()
    def observe(self, idx: np.ndarray) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Render, localize and score cameras ``idx`` (k,). -> (observation, info) entries of shape (k, ...).

        ``info`` lacks ``collision`` (the caller knows it); ``success`` is computed here. In chunks when
        ``inference_threads`` or ``inference_processes`` is above one (see the module docstring); the last
        chunk runs in the calling thread. Threads: the calling thread renders the chunks in order and hands
        each to a pool thread as soon as its views exist, so the rendering of the next chunk overlaps the
        inference of the previous one. Processes: each worker renders its own chunk. The timings add each
        phase's mean over the chunks (close to its share of the wall time), except a threaded step's
        render, which adds every chunk's (they run one after the other).
        """
        idx = np.asarray(idx, dtype=np.int64)
        T = self.world_from_cam(idx)
        light = self.conditions[idx].copy()  # RenderConditions (k,): what the views render with
        generators = [self.generators[i] for i in idx]
        bounds = np.linspace(0, len(idx), min(self.chunks, len(idx)) + 1).round().astype(int)
        chunks = [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]
        if self.inference_processes > 1 and len(chunks) > 1:
            parts = self._infer_in_processes(T, light, generators, chunks)
            render_total = False
        else:
            pending = []
            for c in chunks[:-1]:  # to the pool threads, each as soon as its views exist
                views, seconds = self._render(T[c], light[c])
                pending.append(
                    self._inference_pool().submit(self.infer_views, T[c], light[c], generators[c], views, seconds)
                )
            c = chunks[-1]  # in this thread
            last = self.infer_views(T[c], light[c], generators[c])
            parts = [f.result() for f in pending] + [last]
            render_total = True
        images = parts[0].images if len(parts) == 1 else np.concatenate([p.images for p in parts])
        if self.timings is not None:
            for phase in PHASES:
                total = sum(p.seconds[phase] for p in parts)
                self.timings[phase] = self.timings.get(phase, 0.0) + (
                    total if phase == "render" and render_total else total / len(parts)
                )
        score = np.concatenate([p.score for p in parts])
        raw = np.concatenate([p.raw for p in parts])
        samples, log_lik = torch.cat([p.samples for p in parts]), torch.cat([p.log_lik for p in parts])
        obs = {key: np.concatenate([p.obs[key] for p in parts]) for key in parts[0].obs}
        info = {key: np.concatenate([p.info[key] for p in parts]) for key in parts[0].info}
        cfg = self.cfg
        uncertainty = observed_uncertainty(raw)
        d_m, d_deg = distance_to_trajectory(T, self.mapped_reference)
        obs["uncertainty"] = uncertainty[:, None].astype(np.float32)
        if cfg.observe_change:  # U_t - U_(t-1); 0 at an episode's first view (previous: NaN, see start())
            prev = self.previous_uncertainty[idx]
            change = np.where(np.isnan(prev), 0.0, uncertainty - np.nan_to_num(prev))
            obs["uncertainty_change"] = change[:, None].astype(np.float32)
        if cfg.include_image:
            obs["image"] = images
        obs = {key: obs[key] for key in self.observation_space.spaces}  # the space's key order
        info = {
            "world_from_cam": T,
            **info,
            "distance_to_map_m": d_m,
            "distance_to_map_deg": d_deg,
            "epistemic_score": score,
            "uncertainty": uncertainty,
            "uncertainty_raw": raw,
            "light_scale": self.light_scale[idx].copy(),
        }
        t_m, r_deg = self.success_thresholds
        info["confident"] = raw < self.confident_uncertainty
        info["success"] = (info["t_err_m"] < t_m) & (info["r_err_deg"] < r_deg) & info["confident"]
        self._remember(idx, images, samples, log_lik, info)
        return obs, info

    def _infer_in_processes(
        self, T: np.ndarray, light: np.ndarray, generators: list, chunks: list[slice]
    ) -> list[_Chunk]:
        """The chunks but the last in the worker processes (all sent at once), the last in this thread."""
        workers = self._inference_workers()
        sent = []
        try:
            for j, c in enumerate(chunks[:-1]):
                workers.send(j, (T[c], light[c], [g.get_state().numpy() for g in generators[c]]))
                sent.append(j)
            last = self.infer_views(T[chunks[-1]], light[chunks[-1]], generators[chunks[-1]])
            parts = []
            for j, c in enumerate(chunks[:-1]):
                sent.remove(j)
                chunk, states = workers.receive(j)
                for g, state in zip(generators[c], states):
                    g.set_state(torch.from_numpy(state))
                samples, log_lik = torch.from_numpy(chunk.samples), torch.from_numpy(chunk.log_lik)
                parts.append(chunk._replace(samples=samples, log_lik=log_lik))
        finally:
            for j in sent:  # this thread's chunk or a worker failed: collect the answers still due
                try:
                    workers.receive(j)
                except Exception:  # noqa: BLE001 - the first error is the one raised
                    pass
        return parts + [last]

    def _render(self, world_from_cam: np.ndarray, light_scale: np.ndarray) -> tuple[np.ndarray, float]:
        """The k views (k, H, W, 3) uint8 in one ``render_many`` call (one light scale per view). -> (views, seconds)."""
        t0 = time.perf_counter()
        images = self.renderer.render_many(self.scene, world_from_cam, conditions=as_conditions(light_scale))
        return images, time.perf_counter() - t0

    def _inference_pool(self) -> ThreadPoolExecutor:
        """The ``inference_threads - 1`` pool threads of chunked inference (one intra-op thread each)."""
        if self._pool is None:
            self._pool = ThreadPoolExecutor(
                self.inference_threads - 1,
                thread_name_prefix="cvae-reloc-inference",
                initializer=torch.set_num_threads,  # per thread: OpenMP and MKL keep one pool per caller
                initargs=(1,),
            )
        if torch.get_num_threads() != 1 and not self._warned_threads:
            self._warned_threads = True
            logger.warning(
                "torch's intra-op threads were set to %d after the env set them to 1 for inference_threads=%d; "
                "the inference threads now oversubscribe the cores",
                torch.get_num_threads(),
                self.inference_threads,
            )
        return self._pool

    def _inference_workers(self) -> ProcessWorkers:
        """The ``inference_processes - 1`` worker processes (started at the first chunked step)."""
        if self._workers is None:
            logger.info("starting %d inference worker process(es)", self.inference_processes - 1)
            workers = ProcessWorkers(_ChunkServer(self.cfg), self.inference_processes - 1, name="cvae-reloc-inference")
            mine = backbone_fingerprint(self.model)
            for j, theirs in enumerate(workers.ready):
                if theirs != mine:
                    workers.close()
                    raise RuntimeError(
                        f"inference worker {j} loaded other weights than this env from {self.setup.checkpoint_path} "
                        "(was the checkpoint replaced after the env was made?)"
                    )
            self._workers = workers
        return self._workers

    @torch.no_grad()
    def infer_views(
        self,
        world_from_cam: np.ndarray,
        light_scale: np.ndarray,
        generators: list[torch.Generator],
        images: np.ndarray | None = None,
        render_seconds: float = 0.0,
    ) -> _Chunk:
        """Render (unless ``images`` are given), localize, score and summarize k cameras with true poses
        (k, 4, 4), light scales (k,) and one generator each (advanced by the draws)."""
        if images is None:
            images, render_seconds = self._render(world_from_cam, light_scale)
        cuda = self.setup.device.type == "cuda" and self.timings is not None
        t0 = time.perf_counter()
        feats = self.model.features(images)
        if cuda:
            torch.cuda.synchronize(self.setup.device)
        t1 = time.perf_counter()
        score, raw, samples, log_lik = self._uncertainty(feats, generators)
        if cuda:
            torch.cuda.synchronize(self.setup.device)
        t2 = time.perf_counter()
        obs, info = summarize(samples, world_from_cam, self.t_lo, self.t_hi, self._spread_high)
        return _Chunk(
            images,
            score.to("cpu", torch.float64).numpy(),
            raw.to("cpu", torch.float64).numpy(),
            samples,
            log_lik,
            obs,
            info,
            {"render": render_seconds, "backbone": t1 - t0, "scoring": t2 - t1},
        )

    def _uncertainty(self, feats: torch.Tensor, generators: list[torch.Generator]):
        """The source's numbers for k views: (score (k,), raw uncertainty (k,), samples (k, N, 4, 4), log_lik (k, N))."""
        model, cfg, source = self.model, self.cfg, self.cfg.uncertainty
        N = cfg.n_samples
        if source == "cycle":  # N decoder rows, no importance sampling: the fast option
            samples = model.sample_poses(features=feats, n=N, generator=generators)
            cycle = model.cycle_distance(samples, features=feats)  # (k, N) metres
            nan = torch.full((feats.shape[0],), float("nan"), dtype=torch.float64)
            return nan, cycle.median(-1).values, samples, -cycle
        score, samples, log_lik = model.epistemic_score(
            features=feats, n=N, m=cfg.m_samples, generator=generators, return_samples=True
        )
        if source == "score":
            return score, -score, samples, log_lik
        exact = model.exact_log_likelihood(samples, features=feats).mean(-1)  # (k,) float64
        raw = exact - score.double() if source == "gap" else -exact
        return score, raw, samples, log_lik

    @property
    def mapped_calibration(self) -> dict[str, np.ndarray]:
        """The checkpoint's own numbers on :data:`CALIBRATION_VIEWS` held-out mapped views (the views a
        ``"mapped"`` start draws: ``Scene.test_poses`` with a fixed seed), computed at the first need (fixed
        generators), then kept: ``raw`` (the source's raw uncertainty), ``t_err_m`` and ``r_err_deg`` of the
        point estimate (k,)."""
        if self._calibration is None:
            T = self.scene.test_poses(CALIBRATION_VIEWS, np.random.default_rng(CALIBRATION_SEED))
            gens = [torch.Generator().manual_seed(10_000 + i) for i in range(len(T))]
            chunk = self.infer_views(T, np.ones(len(T)), gens)
            self._calibration = {
                "raw": chunk.raw,
                "t_err_m": chunk.info["t_err_m"].astype(np.float64),
                "r_err_deg": chunk.info["r_err_deg"].astype(np.float64),
            }
        return self._calibration

    @property
    def confident_uncertainty(self) -> float:
        """The raw uncertainty below which a view counts as confident (success needs it): ``cfg`` or the
        checkpoint's mapped 90th percentile for the paper's score; for another source, its 90th percentile
        on the :attr:`mapped_calibration` views."""
        if self.cfg.confident_uncertainty is not None or self.cfg.uncertainty == "score":
            return self.setup.confident_uncertainty
        return float(np.percentile(self.mapped_calibration["raw"], 90))

    @property
    def success_thresholds(self) -> tuple[float, float]:
        """(metres, degrees) within which the point estimate counts as correct: ``success_t_m`` /
        ``success_r_deg`` where given, else the ``success_quantile`` of the checkpoint's own point-estimate
        errors on the :attr:`mapped_calibration` views (the task asks for the accuracy the model has on the
        map, not more)."""
        cfg = self.cfg
        q = 100.0 * cfg.success_quantile
        t_m = (
            cfg.success_t_m
            if cfg.success_t_m is not None
            else float(np.percentile(self.mapped_calibration["t_err_m"], q))
        )
        r_deg = (
            cfg.success_r_deg
            if cfg.success_r_deg is not None
            else float(np.percentile(self.mapped_calibration["r_err_deg"], q))
        )
        return t_m, r_deg

    def _remember(self, idx, images, samples, log_lik, info) -> None:
        self._last_images[idx] = images
        self._last_samples[idx] = samples.to("cpu", torch.float64).numpy()
        self._last_log_lik[idx] = log_lik.to("cpu", torch.float64).numpy()
        for key, value in info.items():
            if key not in self._last_info:
                self._last_info[key] = np.zeros((self.num_envs, *value.shape[1:]), dtype=value.dtype)
            self._last_info[key][idx] = value
        self.observed[idx] = True

    # ------------------------------------------------------------------------------------------
    # rewards and frames

    def reward(self, idx: np.ndarray, info: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """The configured reward of cameras ``idx`` for the step whose ``info`` is given. -> (reward, terminated)."""
        outcome = StepOutcome(info["uncertainty"], self.previous_uncertainty[idx].copy(), info["success"], info)
        reward, terminated = self.reward_fn(outcome, self.reward_params)
        reward = np.asarray(reward, dtype=np.float64).reshape(len(idx))
        terminated = np.asarray(terminated, dtype=bool).reshape(len(idx))
        self.previous_uncertainty[idx] = info["uncertainty"]
        return reward, terminated

    def begin_episode(self, idx: np.ndarray, info: dict[str, np.ndarray]) -> None:
        """After a reset's observation: the reward's previous uncertainty is the start's."""
        self.previous_uncertainty[idx] = info["uncertainty"]

    def frame(self, i: int) -> np.ndarray:
        """``rgb_array`` frame of camera ``i`` (:func:`envs.rendering.compose_frame`)."""
        if self.closed:
            raise RuntimeError("render() after close(): the env is closed; make a new one")
        if not self.observed[i]:
            raise RuntimeError("call reset() before render()")
        last = {
            "image": self._last_images[i],
            "samples": self._last_samples[i],
            "log_lik": self._last_log_lik[i],
            "info": {key: value[i] for key, value in self._last_info.items()},
        }
        return compose_frame(self.scene, last, self.mapped_reference)

    def close(self) -> None:
        # The GL renderer is process-wide (pyrender's delete() tears down the shared EGL display), so
        # closing only drops references; closing twice is harmless.
        self._renderer = None
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        if self._workers is not None:
            self._workers.close()
            self._workers = None
        self.observed[:] = False
        self.closed = True
