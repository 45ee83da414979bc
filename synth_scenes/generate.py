"""Dataset generation: ``GenerateConfig`` → planned poses → rendered frames → a dataset directory.

Reliability (see ``partial.py`` and ``shards.py``):

* Every output path is checked before any work (an output that is a file, an unwritable parent,
  a directory holding something else); frame counts are bounded (:data:`MAX_FRAMES`).
* Frames are written one by one, atomically, into ``DIR.partial`` under a lock, each file's size and
  SHA-256 recorded first; ``poses.txt``, the manifest (the completion marker) and
  ``checksums.sha256`` (every file's SHA-256) last; then the directory is renamed to ``DIR``.
* An interrupted run (exception, Ctrl-C, SIGTERM, SIGKILL) leaves ``DIR.partial``; rerunning with the
  same config hash resumes it, rendering only the missing frames and those whose files no longer
  match their records (named in a warning): the result is byte-identical to an uninterrupted run.
  SIGTERM is handled like SIGINT (:class:`Terminated`, a ``KeyboardInterrupt``).
* Rerunning when ``DIR`` holds a dataset with the same config hash skips the work; different
  arguments raise ``ValueError`` unless ``overwrite``.
* ``workers > 1`` (local processes) or ``executor="ray"`` render shards (frame ranges) in parallel;
  each shard is written atomically and merged; the dataset is byte-identical to ``workers = 1``.

Random streams are derived from ``seed`` and *names* (split, OOD family, level value), never from a
position in a list, so adding a family or a level leaves every other set unchanged.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import signal
import threading
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from .config import SceneConfig, canonical_json
from .dataset import (
    DEPTH_SCALE_M,
    FORMAT_NAME,
    FORMAT_VERSION,
    IMAGES_DIR,
    MANIFEST,
    POSES,
    read_manifest,
    write_checksums,
)
from .distance import distance_to_trajectory
from .frames import FrameJob, depth_name, frame_name, render_frames
from .geometry import intrinsics_from_fov
from .ood import OOD_FAMILIES, axis_distance, get_ood_family, name_code
from .partial import PartialDir, check_output_path, partial_path
from .posefile import write_pose_file
from .registry import make_scene
from .safe_io import atomic_write_text, file_sha256, write_errors
from .scene import Scene
from .shards import (
    DEFAULT_CONNECT_TIMEOUT,
    EXECUTORS,
    ShardReport,
    ShardTask,
    check_connect_timeout,
    check_executor,
    check_ray_address,
    run_shards,
    shard_ranges,
)

__all__ = [
    "GenerateConfig",
    "generate_dataset",
    "GENERATE_PRESETS",
    "SPLITS",
    "plan_frames",
    "FramePlan",
    "Terminated",
    "sigterm_as_interrupt",
    "MAX_FRAMES",
    "MAX_LEVELS",
    "DEFAULT_SCENE_SEED",
    "GENERATOR_VERSION",
]

logger = logging.getLogger(__name__)

SPLITS = ("train", "test", "ood")
GENERATOR_VERSION = 2
"""Bumped when scene geometry, sampling or rendering changes, so old datasets do not count as up to
date. 2: name-derived seeds per OOD family and level, the new renderer."""
MAX_FRAMES = 100_000
"""Most frames of one dataset (``frames`` × number of levels for ``ood``)."""
MAX_LEVELS = 100
DEFAULT_SCENE_SEED = 0
"""The scene seed of every set that names none (``--scene-seed``): train, test and OOD sets then show one
scene whatever their pose sampling ``seed``."""
MAX_WORKERS = 256
_CHUNK = 16  # frames per shard when the number of shards is left to the executor
_EXECUTION_FIELDS = (
    "workers",
    "out",
    "overwrite",
    "progress",
    "shards",
    "executor",
    "address",
    "connect_timeout",
    "retries",
)


class Terminated(KeyboardInterrupt):
    """SIGTERM received during generation (handled like Ctrl-C: the partial directory is kept)."""


def _positive_int(name: str, value: Any, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 1 <= int(value) <= high:
        raise ValueError(f"{name} must be an integer in [1, {high}], got {value!r}")
    return int(value)


@dataclass(frozen=True)
class GenerateConfig:
    """What to generate, and how.

    ``family``/``params``/``scene_seed``/``lighting`` define the scene; ``split`` is ``train`` (mapped
    trajectory), ``test`` (same path, new samples) or ``ood`` (``ood`` family at ``levels``, default: the
    scene's levels for the family; ``frames`` is then per level). ``size`` is an int (square) or (width,
    height); ``yfov`` in degrees. ``seed`` drives only the pose sampling (train/test/ood streams differ):
    every set made with the default ``scene_seed`` shows the same scene, whatever its ``seed``, so a test
    or OOD set pairs with its training set by keeping that set's ``scene_seed`` (``scene.seed`` in its
    manifest). Earlier versions seeded the scene with ``seed`` where ``scene_seed`` was not given: such a
    set's manifest records the scene seed it used (``scene.seed``), and passing it as ``scene_seed``
    reproduces the set, config hash included.

    Execution fields (not part of the config hash, so they never change the result): ``workers``
    (local render processes, or CPUs of a Ray instance started here), ``executor`` (``"local"`` |
    ``"ray"``), ``shards`` (frame ranges handed to parallel workers; ``None``: ranges of 16 frames),
    ``address`` (Ray cluster: ``"auto"`` or ``"HOST:PORT"``; ``None`` starts a local Ray),
    ``connect_timeout`` (seconds to wait for the ``address`` cluster to answer, default 30; then
    ``ClusterUnreachable``, a ``ValueError``), ``retries`` (per failed shard), ``out``, ``overwrite``,
    ``progress``.
    """

    family: str = "corridor"
    params: Mapping[str, Any] = field(default_factory=dict)
    split: str = "train"
    ood: str | None = None
    levels: tuple[float, ...] | None = None
    frames: int = 200
    size: int | tuple[int, int] = 128
    yfov: float = 70.0
    seed: int = 0
    scene_seed: int = DEFAULT_SCENE_SEED
    lighting: str = "default"
    depth: bool = False
    workers: int = 1
    out: str | os.PathLike = "outputs/dataset"
    overwrite: bool = False
    progress: bool = True
    shards: int | None = None
    executor: str = "local"
    address: str | None = None
    connect_timeout: float = DEFAULT_CONNECT_TIMEOUT
    retries: int = 2

    def __post_init__(self) -> None:
        if not isinstance(self.params, Mapping):
            raise ValueError(f"params must be a mapping, got {type(self.params).__name__}")
        object.__setattr__(self, "params", dict(self.params))
        if self.split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {self.split!r}")
        if self.split == "ood":
            if not isinstance(self.ood, str):
                raise ValueError(f"split 'ood' needs ood, one of {list(OOD_FAMILIES)}, got {self.ood!r}")
            try:
                family = get_ood_family(self.ood)
            except ValueError:
                raise ValueError(f"split 'ood' needs ood, one of {list(OOD_FAMILIES)}, got {self.ood!r}") from None
        elif self.ood is not None or self.levels is not None:
            raise ValueError(f"ood/levels only apply to split 'ood' (split is {self.split!r})")
        if self.levels is not None:
            if isinstance(self.levels, (str, bytes)) or not hasattr(self.levels, "__iter__"):
                raise ValueError(f"levels must be a non-empty list of numbers, got {self.levels!r}")
            levels = tuple(self.levels)
            if not 1 <= len(levels) <= MAX_LEVELS:
                raise ValueError(f"levels must be a non-empty list of at most {MAX_LEVELS} numbers, got {len(levels)}")
            levels = tuple(family.check_level(v) for v in levels)
            if len(set(levels)) != len(levels):
                raise ValueError(f"levels must be distinct, got {list(levels)}")
            object.__setattr__(self, "levels", levels)
        object.__setattr__(self, "frames", _positive_int("frames", self.frames, MAX_FRAMES))
        if self.levels is not None and self.frames * len(self.levels) > MAX_FRAMES:
            raise ValueError(
                f"frames x levels = {self.frames} x {len(self.levels)} exceeds the maximum of {MAX_FRAMES} frames"
            )
        size = (self.size, self.size) if isinstance(self.size, (int, np.integer)) else self.size
        try:
            size = tuple(size)
        except TypeError:
            size = ()
        if len(size) != 2 or any(
            isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 8 <= int(v) <= 4096 for v in size
        ):
            raise ValueError(f"size must be an int or (width, height) in [8, 4096], got {self.size!r}")
        object.__setattr__(self, "size", (int(size[0]), int(size[1])) if size[0] != size[1] else int(size[0]))
        if (
            isinstance(self.yfov, bool)
            or not isinstance(self.yfov, (int, float))
            or not 1.0 <= float(self.yfov) <= 170.0
        ):
            raise ValueError(f"yfov must be in [1, 170] degrees, got {self.yfov!r}")
        object.__setattr__(self, "workers", _positive_int("workers", self.workers, MAX_WORKERS))
        if self.shards is not None:
            object.__setattr__(self, "shards", _positive_int("shards", self.shards, MAX_FRAMES))
        object.__setattr__(self, "retries", _nonneg_int("retries", self.retries, 10))
        if self.executor not in EXECUTORS:
            raise ValueError(f"executor must be one of {EXECUTORS}, got {self.executor!r}")
        if self.address is not None:
            if self.executor != "ray":
                raise ValueError(f"address is only for executor 'ray' (executor is {self.executor!r})")
            if not isinstance(self.address, str) or not (self.address == "auto" or ":" in self.address):
                raise ValueError(f"address must be 'auto' or HOST:PORT, got {self.address!r}")
        object.__setattr__(self, "connect_timeout", check_connect_timeout(self.connect_timeout))
        object.__setattr__(self, "seed", _nonneg_int("seed", self.seed, 2**63 - 1))
        object.__setattr__(self, "scene_seed", _nonneg_int("scene_seed", self.scene_seed, 2**63 - 1))
        if not isinstance(self.out, (str, os.PathLike)) or not str(self.out):
            raise ValueError("out must be a directory path")
        self.scene_config()  # validates family, params and lighting

    @property
    def width(self) -> int:
        return self.size if isinstance(self.size, int) else self.size[0]

    @property
    def height(self) -> int:
        return self.size if isinstance(self.size, int) else self.size[1]

    @property
    def parallel(self) -> bool:
        """Whether frames are rendered by shards in other processes (not in this one)."""
        return self.executor == "ray" or self.workers > 1

    def scene_config(self) -> SceneConfig:
        return SceneConfig(self.family, dict(self.params), self.scene_seed, self.lighting)

    def identity(self) -> dict[str, Any]:
        """The result-defining fields (JSON), hashed by :meth:`digest`."""
        d = {k: v for k, v in asdict(self).items() if k not in _EXECUTION_FIELDS}
        d["params"] = self.scene_config().resolved_params()
        d["levels"] = list(d["levels"]) if d["levels"] is not None else None
        d["size"] = [self.width, self.height]
        return d

    def __hash__(self) -> int:  # params is a dict
        return hash((self.digest(), *(str(getattr(self, k)) for k in _EXECUTION_FIELDS)))

    def digest(self) -> str:
        payload = {"format_version": FORMAT_VERSION, "generator_version": GENERATOR_VERSION, **self.identity()}
        return hashlib.sha256(canonical_json(payload).encode()).hexdigest()[:16]

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> GenerateConfig:
        """A named config from :data:`GENERATE_PRESETS` with ``overrides``."""
        if name not in GENERATE_PRESETS:
            raise ValueError(f"unknown generate preset {name!r}; choose from {sorted(GENERATE_PRESETS)}")
        return cls(**{**GENERATE_PRESETS[name], **overrides})


def _nonneg_int(name: str, value: Any, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= int(value) <= high:
        raise ValueError(f"{name} must be an integer in [0, {high}], got {value!r}")
    return int(value)


GENERATE_PRESETS: dict[str, dict[str, Any]] = {
    "train": {"split": "train", "frames": 200, "size": 128},
    "test": {"split": "test", "frames": 100, "size": 128},
    "tiny": {"split": "train", "frames": 8, "size": 32, "progress": False},
}


@dataclass
class FramePlan:
    """Per-frame poses ``world_from_cam`` (N, 4, 4) and metadata (N,) before rendering; ``conditions``:
    the frames' render conditions (``synth_scenes.image_ood.RenderConditions``; ``None``: clean renders)."""

    world_from_cam: np.ndarray
    ood_family: list[str]
    level: np.ndarray
    light_scale: np.ndarray
    split: str
    conditions: list | None = None

    def __len__(self) -> int:
        return len(self.world_from_cam)


def _stream(cfg: GenerateConfig, *extra: int) -> np.random.Generator:
    """The random stream of a set: seed, then codes derived from names (split, OOD family, level)."""
    codes = [cfg.seed, name_code(cfg.split)]
    if cfg.ood is not None:
        codes.append(get_ood_family(cfg.ood).seed_code)
    return np.random.default_rng(np.random.SeedSequence([*codes, *extra]))


def _level_code(level: float) -> int:
    """Stable code of a level's exact value (not of its position in the list)."""
    return name_code(float(level).hex())


def plan_frames(cfg: GenerateConfig, scene: Scene) -> FramePlan:
    """Sample the poses (and light scales) of a dataset, deterministically from ``cfg.seed``."""
    n = cfg.frames
    if cfg.split == "train":
        poses = scene.mapped_trajectory(n, _stream(cfg))
        return FramePlan(poses, ["none"] * n, np.zeros(n), np.ones(n), "train")
    if cfg.split == "test":
        poses = scene.test_poses(n, _stream(cfg))
        return FramePlan(poses, ["none"] * n, np.zeros(n), np.ones(n), "test")
    family = get_ood_family(cfg.ood)
    levels = cfg.levels if cfg.levels is not None else scene.default_levels(family.name)
    if n * len(levels) > MAX_FRAMES:
        raise ValueError(f"frames x levels = {n} x {len(levels)} exceeds the maximum of {MAX_FRAMES} frames")
    chunks, lv, ls, conds = [], [], [], []
    for level in levels:
        rng = _stream(cfg, _level_code(level))
        chunks.append(scene.ood_poses(family.name, level, n, rng))
        lv.append(np.full(n, level))
        ls.append(np.full(n, scene.ood_light_scale(family.name, level)))
        conds += family.frame_conditions(level, n, cfg.seed)
    return FramePlan(
        np.concatenate(chunks), [family.name] * (n * len(levels)), np.concatenate(lv), np.concatenate(ls), "ood", conds
    )


# ---------------------------------------------------------------------- manifest


def _manifest(cfg: GenerateConfig, scene: Scene, plan: FramePlan, dist_m, dist_deg) -> dict[str, Any]:
    K = intrinsics_from_fov(cfg.width, cfg.height, cfg.yfov)
    ood_distance = axis_distance(plan.ood_family, dist_m, dist_deg, plan.light_scale, plan.level)
    frames = [
        {
            "name": frame_name(i),
            "split": plan.split,
            "ood_family": plan.ood_family[i],
            "level": float(plan.level[i]),
            "distance_m": float(dist_m[i]),
            "distance_deg": float(dist_deg[i]),
            "light_scale": float(plan.light_scale[i]),
            "ood_distance": float(ood_distance[i]),
            "world_from_cam": plan.world_from_cam[i].tolist(),
            **(plan.conditions[i].record() if plan.conditions else {}),
        }
        for i in range(len(plan))
    ]
    levels = sorted(set(plan.level.tolist()), key=list(plan.level).index) if cfg.split == "ood" else []
    family = get_ood_family(cfg.ood) if cfg.ood is not None else None
    return {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "complete": True,
        "generator_version": GENERATOR_VERSION,
        "config_hash": cfg.digest(),
        "generate_config": cfg.identity(),
        "scene": scene.config.to_dict(),
        "scene_params": scene.params.to_dict(),
        "family": scene.family,
        "split": cfg.split,
        "ood_family": cfg.ood,
        "ood": None
        if family is None
        else {
            "name": family.name,
            "kind": family.kind,
            "unit": family.unit,
            "distance_unit": family.distance_unit,
            "in_distribution_level": family.in_distribution_level,
        },
        "levels": levels,
        "seed": cfg.seed,
        "width": cfg.width,
        "height": cfg.height,
        "yfov_deg": float(cfg.yfov),
        "intrinsics": K.tolist(),
        "camera_convention": "world_from_cam, OpenGL camera axes (x right, y up, looking along -z), world y up",
        "depth": bool(cfg.depth),
        "depth_unit_m": DEPTH_SCALE_M if cfg.depth else None,
        "mapped_extent": scene.mapped_extent,
        "symmetry": scene.symmetry_description,
        "landmarks": scene.landmarks,
        "num_frames": len(plan),
        "frames": frames,
    }


# ---------------------------------------------------------------------- the output directory


def _check_existing(out: Path, cfg: GenerateConfig) -> bool:
    """True if ``out`` already holds this dataset (skip); raises if it holds something else."""
    if not out.exists():
        return False
    try:
        manifest = read_manifest(out)
    except (ValueError, FileNotFoundError) as exc:
        if out.is_dir() and not any(out.iterdir()):
            return False
        if cfg.overwrite:
            if (out / MANIFEST).is_file() or (out / IMAGES_DIR).is_dir():
                return False
            raise ValueError(f"refusing to overwrite {out}: it is not a synth_scenes dataset ({exc})") from None
        raise ValueError(
            f"{out} exists and is not a complete dataset ({exc}); use overwrite (--overwrite) "
            "or another output directory"
        ) from None
    if manifest.get("config_hash") == cfg.digest() and not cfg.overwrite:
        logger.info("%s already holds this dataset (config hash %s): skipping", out, cfg.digest())
        return True
    if not cfg.overwrite:
        raise ValueError(
            f"{out} holds a dataset generated with different arguments (config hash "
            f"{manifest.get('config_hash')} != {cfg.digest()}); use overwrite (--overwrite) "
            "or another output directory"
        )
    return False


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Turn SIGTERM into :class:`Terminated` in the block (main thread, default handler only), so that
    ``finally`` blocks run and temporary files go (generation here, the benchmark's cells in reloc)."""
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGTERM) not in (
        signal.SIG_DFL,
        None,
    ):
        yield
        return

    received: list[int] = []

    def handler(signum: int, frame: Any) -> None:
        received.append(signum)
        raise Terminated(f"terminated by signal {signum}")

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    except Terminated:
        raise
    except Exception as exc:
        if received:  # the handler's exception was replaced on its way out (ctypes wraps it in ArgumentError)
            raise Terminated(f"terminated by signal {received[0]}") from exc
        raise
    finally:
        signal.signal(signal.SIGTERM, old)


_sigterm_as_interrupt = sigterm_as_interrupt  # its name in the tests


# ---------------------------------------------------------------------- rendering


def _job(cfg: GenerateConfig, scene: Scene, plan: FramePlan, indices: np.ndarray) -> FrameJob:
    return FrameJob(
        scene=scene.config.to_dict(),
        width=cfg.width,
        height=cfg.height,
        yfov=float(cfg.yfov),
        depth=cfg.depth,
        indices=indices,
        world_from_cam=plan.world_from_cam[indices],
        light_scale=plan.light_scale[indices],
        conditions=None if plan.conditions is None else tuple(plan.conditions[i] for i in indices),
    )


def _render_missing(
    cfg: GenerateConfig,
    scene: Scene,
    plan: FramePlan,
    part: PartialDir,
    missing: np.ndarray,
    on_frame: Callable[[int, int], None] | None,
) -> None:
    n = len(plan)
    done = n - len(missing)
    bar = tqdm(
        total=n,
        initial=done,
        desc=f"{cfg.family}/{cfg.split}" + (f"/{cfg.ood}" if cfg.ood else ""),
        unit="frame",
        disable=not cfg.progress,
        leave=False,
    )
    counter = [done]

    def frame_done(_index: int) -> None:
        counter[0] += 1
        bar.update(1)
        if on_frame is not None:
            on_frame(counter[0], n)

    try:
        if not cfg.parallel:
            render_frames(_job(cfg, scene, plan, missing), part.path, scene=scene, on_frame=frame_done)
            return
        ranges = shard_ranges(n, cfg.shards if cfg.shards is not None else math.ceil(n / _CHUNK))
        shard_root = part.shard_root().resolve()
        shard_root.mkdir(exist_ok=True)
        tasks = []
        for a, b in ranges:
            idx = missing[(missing >= a) & (missing < b)]
            if len(idx):
                tasks.append(ShardTask(a, b, _job(cfg, scene, plan, idx), str(shard_root)))

        def merge(report: ShardReport) -> None:
            for _ in range(part.merge_shard(Path(report.path))):
                frame_done(-1)

        logger.info(
            "rendering %d frames in %d shards (%s executor, %d workers)",
            len(missing),
            len(tasks),
            cfg.executor,
            cfg.workers,
        )
        run_shards(
            tasks,
            executor=cfg.executor,
            workers=cfg.workers,
            retries=cfg.retries,
            address=cfg.address,
            connect_timeout=cfg.connect_timeout,
            on_done=merge,
        )
    finally:
        bar.close()


def _frame_files(index: int, depth: bool) -> list[str]:
    return [frame_name(index), *([depth_name(index)] if depth else [])]


def generate_dataset(cfg: GenerateConfig, *, on_frame: Callable[[int, int], None] | None = None) -> Path:
    """Generate the dataset described by ``cfg`` into ``cfg.out``; returns the directory.

    Resumes ``DIR.partial`` left by an interrupted run of the same config. ``on_frame(done,
    total)`` is called in this process after each frame is on disk (an exception raised there
    interrupts generation like Ctrl-C: the frames written so far are kept for a resume).
    Raises ``ValueError`` (before any work) for bad output paths, ``ClusterUnreachable`` (a
    ``ValueError``, within ``connect_timeout``) when the Ray cluster at ``address`` does not answer,
    ``OutputInUse`` when another live process writes ``DIR``, ``ShardFailed`` when a shard keeps failing.

    With ``workers > 1`` worker processes are *spawned*: a script calling this must guard its
    entry point with ``if __name__ == "__main__":``.
    """
    if not isinstance(cfg, GenerateConfig):
        raise ValueError(f"generate_dataset needs a GenerateConfig, got {type(cfg).__name__}")
    check_executor(cfg.executor)
    out = check_output_path(cfg.out)
    if _check_existing(out, cfg):
        return out
    if cfg.executor == "ray" and cfg.address is not None:  # before the lock: a dead cluster holds nothing
        check_ray_address(cfg.address, cfg.connect_timeout)
    scene = make_scene(cfg.scene_config())
    plan = plan_frames(cfg, scene)  # every level checked before anything is written
    dist_m, dist_deg = distance_to_trajectory(plan.world_from_cam, scene.reference_trajectory())
    # a full disk or an unwritable output: OutputWriteError naming the path (the partial directory stays)
    with write_errors(partial_path(out)), sigterm_as_interrupt(), PartialDir(out, cfg.digest()) as part:
        if _check_existing(out, cfg):  # another process may have finished it while we planned
            return out
        n = len(plan)
        done = part.verify_frames(n, cfg.depth).complete  # damaged frames are removed and named in a warning
        missing = np.setdiff1d(np.arange(n), done).astype(int)
        if part.resumed or len(missing) < n:
            logger.info("resuming %s: %d of %d frames already written", part.path, n - len(missing), n)
        logger.info("generating %d %s frames of %s into %s", n, cfg.split, cfg.family, out)
        if len(missing):
            _render_missing(cfg, scene, plan, part, missing, on_frame)
        check = part.verify_frames(n, cfg.depth)
        if len(check.complete) != n:
            lost = sorted(set(range(n)) - set(check.complete))
            raise OSError(
                f"{len(lost)} frame(s) of {part.path} are missing or damaged after rendering "
                f"({', '.join(frame_name(i) for i in lost[:5])}{', ...' if len(lost) > 5 else ''}); "
                "rerun to render them"
            )
        write_pose_file(
            part.path / POSES,
            [frame_name(i) for i in range(n)],
            plan.world_from_cam,
            header=f"synth_scenes {scene.family} split={cfg.split} config_hash={cfg.digest()}",
        )
        manifest = _manifest(cfg, scene, plan, dist_m, dist_deg)
        atomic_write_text(part.path / MANIFEST, json.dumps(manifest, indent=1))  # completion marker
        sums = {name: check.sha256[name] for i in range(n) for name in _frame_files(i, cfg.depth)}
        sums.update({name: file_sha256(part.path / name) for name in (POSES, MANIFEST)})
        write_checksums(part.path, sums)  # last: every file's SHA-256 (synth-scenes verify)
        part.publish()
    return out
