"""Dataset generation: ``GenerateConfig`` → poses → rendered frames → an atomic dataset directory.

Writing is atomic: everything goes to ``DIR.tmp-<pid>`` and the manifest (the completion
marker) is written last, then the directory is renamed to ``DIR``. On any exception,
KeyboardInterrupt included, the temporary directory is removed. Rerunning with the same
arguments when ``DIR`` holds a dataset with the same config hash skips the work; different
arguments raise ``ValueError`` unless ``overwrite``.

With ``workers > 1`` frames are split into contiguous chunks rendered by 'spawn'
worker processes, each with its own lazily created renderer; output is identical to
``workers = 1``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import multiprocessing as mp
import os
import shutil
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from tqdm.auto import tqdm

from .config import SceneConfig, canonical_json
from .dataset import (
    DEPTH_DIR,
    DEPTH_SCALE_M,
    FORMAT_NAME,
    FORMAT_VERSION,
    IMAGES_DIR,
    MANIFEST,
    POSES,
    read_manifest,
)
from .distance import distance_to_trajectory
from .geometry import intrinsics_from_fov
from .posefile import write_pose_file
from .scene import OOD_FAMILIES, Scene

__all__ = ["GenerateConfig", "generate_dataset", "GENERATE_PRESETS", "SPLITS", "plan_frames", "FramePlan"]

logger = logging.getLogger(__name__)

SPLITS = ("train", "test", "ood")
GENERATOR_VERSION = 1
"""Bumped when scene geometry or rendering changes, so old datasets do not count as up to date."""
_CHUNK = 16  # frames per worker task (contiguous)


@dataclass(frozen=True)
class GenerateConfig:
    """What to generate.

    ``family``/``params``/``scene_seed``/``lighting`` define the scene (``scene_seed=None``:
    ``seed``); ``split`` is ``train`` (mapped trajectory), ``test`` (same path, new samples)
    or ``ood`` (``ood`` family at ``levels``, default: the family's levels; ``frames`` is
    then per level). ``size`` is an int (square) or (width, height); ``yfov`` in degrees.
    ``seed`` drives the pose sampling (train/test/ood streams differ). ``workers``, ``out``,
    ``overwrite`` and ``progress`` do not change the result (not part of the config hash).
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
    scene_seed: int | None = None
    lighting: str = "default"
    depth: bool = False
    workers: int = 1
    out: str | os.PathLike = "outputs/dataset"
    overwrite: bool = False
    progress: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.params, Mapping):
            raise ValueError(f"params must be a mapping, got {type(self.params).__name__}")
        object.__setattr__(self, "params", dict(self.params))
        if self.split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {self.split!r}")
        if self.split == "ood":
            if self.ood not in OOD_FAMILIES:
                raise ValueError(f"split 'ood' needs ood in {list(OOD_FAMILIES)}, got {self.ood!r}")
        elif self.ood is not None or self.levels is not None:
            raise ValueError(f"ood/levels only apply to split 'ood' (split is {self.split!r})")
        if self.levels is not None:
            levels = tuple(float(v) for v in self.levels)
            if not levels or not all(math.isfinite(v) for v in levels):
                raise ValueError(f"levels must be a non-empty list of finite numbers, got {self.levels!r}")
            object.__setattr__(self, "levels", levels)
        if isinstance(self.frames, bool) or int(self.frames) != self.frames or int(self.frames) < 1:
            raise ValueError(f"frames must be a positive integer, got {self.frames!r}")
        object.__setattr__(self, "frames", int(self.frames))
        size = (self.size, self.size) if isinstance(self.size, (int, np.integer)) else tuple(self.size)
        if len(size) != 2 or any(isinstance(v, bool) or int(v) != v or not 8 <= int(v) <= 4096 for v in size):
            raise ValueError(f"size must be an int or (width, height) in [8, 4096], got {self.size!r}")
        object.__setattr__(self, "size", (int(size[0]), int(size[1])) if size[0] != size[1] else int(size[0]))
        if not 1.0 <= float(self.yfov) <= 170.0:
            raise ValueError(f"yfov must be in [1, 170] degrees, got {self.yfov}")
        if isinstance(self.workers, bool) or int(self.workers) != self.workers or int(self.workers) < 1:
            raise ValueError(f"workers must be a positive integer, got {self.workers!r}")
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or int(self.seed) < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        if not str(self.out):
            raise ValueError("out must be a directory path")
        self.scene_config()  # validates family, params and lighting

    @property
    def width(self) -> int:
        return self.size if isinstance(self.size, int) else self.size[0]

    @property
    def height(self) -> int:
        return self.size if isinstance(self.size, int) else self.size[1]

    def scene_config(self) -> SceneConfig:
        seed = self.seed if self.scene_seed is None else self.scene_seed
        return SceneConfig(self.family, dict(self.params), seed, self.lighting)

    def identity(self) -> dict[str, Any]:
        """The result-defining fields (JSON), hashed by :meth:`digest`."""
        d = {k: v for k, v in asdict(self).items() if k not in ("workers", "out", "overwrite", "progress")}
        d["params"] = self.scene_config().resolved_params()
        d["scene_seed"] = self.scene_config().seed
        d["levels"] = list(d["levels"]) if d["levels"] is not None else None
        d["size"] = [self.width, self.height]
        return d

    def __hash__(self) -> int:  # params is a dict
        return hash((self.digest(), str(self.out), self.workers, self.overwrite, self.progress))

    def digest(self) -> str:
        payload = {"format_version": FORMAT_VERSION, "generator_version": GENERATOR_VERSION, **self.identity()}
        return hashlib.sha256(canonical_json(payload).encode()).hexdigest()[:16]

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> GenerateConfig:
        """A named config from :data:`GENERATE_PRESETS` with ``overrides``."""
        if name not in GENERATE_PRESETS:
            raise ValueError(f"unknown generate preset {name!r}; choose from {sorted(GENERATE_PRESETS)}")
        return cls(**{**GENERATE_PRESETS[name], **overrides})


GENERATE_PRESETS: dict[str, dict[str, Any]] = {
    "train": {"split": "train", "frames": 200, "size": 128},
    "test": {"split": "test", "frames": 100, "size": 128},
    "tiny": {"split": "train", "frames": 8, "size": 32, "progress": False},
}


@dataclass
class FramePlan:
    """Per-frame poses (N, 4, 4) and metadata arrays, before rendering."""

    world_from_cam: np.ndarray
    ood_family: list[str]
    level: np.ndarray
    light_scale: np.ndarray
    split: str

    def __len__(self) -> int:
        return len(self.world_from_cam)


def _stream(cfg: GenerateConfig, *extra: int) -> np.random.Generator:
    split_code = SPLITS.index(cfg.split) + 1
    ood_code = (OOD_FAMILIES.index(cfg.ood) + 1) if cfg.ood else 0
    return np.random.default_rng(np.random.SeedSequence([cfg.seed, split_code, ood_code, *extra]))


def plan_frames(cfg: GenerateConfig, scene: Scene) -> FramePlan:
    """Sample the poses (and light scales) of a dataset, deterministically from ``cfg.seed``."""
    n = cfg.frames
    if cfg.split == "train":
        poses = scene.mapped_trajectory(n, _stream(cfg))
        return FramePlan(poses, ["none"] * n, np.zeros(n), np.ones(n), "train")
    if cfg.split == "test":
        poses = scene.test_poses(n, _stream(cfg))
        return FramePlan(poses, ["none"] * n, np.zeros(n), np.ones(n), "test")
    levels = cfg.levels if cfg.levels is not None else scene.default_levels(cfg.ood)
    chunks, lv, ls = [], [], []
    for i, level in enumerate(levels):
        rng = _stream(cfg, 1000 + i, int(round(level * 1e6)) & 0x7FFFFFFF)
        chunks.append(scene.ood_poses(cfg.ood, level, n, rng))
        lv.append(np.full(n, level))
        ls.append(np.full(n, scene.ood_light_scale(cfg.ood, level)))
    return FramePlan(
        np.concatenate(chunks), [cfg.ood] * (n * len(levels)), np.concatenate(lv), np.concatenate(ls), "ood"
    )


# ---------------------------------------------------------------------- rendering / writing
def _frame_name(i: int) -> str:
    return f"{IMAGES_DIR}/{i:06d}.png"


def _write_frame(root: Path, index: int, rgb: np.ndarray, depth: np.ndarray | None) -> None:
    path = root / _frame_name(index)
    if not cv2.imwrite(str(path), np.ascontiguousarray(rgb[..., ::-1])):
        raise OSError(f"could not write {path}")
    if depth is not None:
        mm = np.clip(np.round(depth / DEPTH_SCALE_M), 0, 65535).astype(np.uint16)
        dpath = root / DEPTH_DIR / Path(_frame_name(index)).name
        if not cv2.imwrite(str(dpath), mm):
            raise OSError(f"could not write {dpath}")


def _render_range(
    scene: Scene,
    renderer,
    root: Path,
    start: int,
    poses: np.ndarray,
    light_scale: np.ndarray,
    depth: bool,
    progress=None,
) -> None:
    for k in range(len(poses)):
        out = renderer.render(scene, poses[k], depth=depth, light_scale=float(light_scale[k]))
        rgb, d = out if depth else (out, None)
        _write_frame(root, start + k, rgb, d)
        if progress is not None:
            progress.update(1)


_worker_state: dict[str, Any] = {}


def _worker_init(scene_cfg: dict, width: int, height: int, yfov: float, depth: bool, root: str, threads: int) -> None:
    os.environ.setdefault("LP_NUM_THREADS", str(threads))  # llvmpipe threads per worker (before GL starts)
    _worker_state.update(scene_cfg=scene_cfg, size=(width, height), yfov=yfov, depth=depth, root=Path(root))


def _worker_chunk(task: tuple[int, np.ndarray, np.ndarray]) -> int:
    from .registry import make_scene  # noqa: PLC0415
    from .render import get_renderer  # noqa: PLC0415

    start, poses, light_scale = task
    st = _worker_state
    if "scene" not in st:
        st["scene"] = make_scene(SceneConfig.from_dict(st["scene_cfg"]))
    renderer = get_renderer(st["size"][0], st["size"][1], st["yfov"])
    _render_range(st["scene"], renderer, st["root"], start, poses, light_scale, st["depth"])
    return len(poses)


def _render_all(cfg: GenerateConfig, scene: Scene, plan: FramePlan, root: Path) -> None:
    n = len(plan)
    bar = tqdm(
        total=n,
        desc=f"{cfg.family}/{cfg.split}" + (f"/{cfg.ood}" if cfg.ood else ""),
        unit="frame",
        disable=not cfg.progress,
        leave=False,
    )
    try:
        if cfg.workers == 1 or n <= _CHUNK:
            from .render import get_renderer  # noqa: PLC0415

            renderer = get_renderer(cfg.width, cfg.height, cfg.yfov)
            _render_range(scene, renderer, root, 0, plan.world_from_cam, plan.light_scale, cfg.depth, bar)
            return
        tasks = [
            (s, plan.world_from_cam[s : s + _CHUNK], plan.light_scale[s : s + _CHUNK]) for s in range(0, n, _CHUNK)
        ]
        workers = min(cfg.workers, len(tasks))
        threads = max(1, (os.cpu_count() or 1) // workers)
        ctx = mp.get_context("spawn")
        pool = ctx.Pool(
            workers,
            initializer=_worker_init,
            initargs=(scene.config.to_dict(), cfg.width, cfg.height, cfg.yfov, cfg.depth, str(root), threads),
        )
        try:
            for done in pool.imap_unordered(_worker_chunk, tasks):
                bar.update(done)
            pool.close()
        except BaseException:
            pool.terminate()
            raise
        finally:
            pool.join()
    finally:
        bar.close()


def _manifest(cfg: GenerateConfig, scene: Scene, plan: FramePlan, dist_m, dist_deg) -> dict[str, Any]:
    K = intrinsics_from_fov(cfg.width, cfg.height, cfg.yfov)
    frames = []
    for i in range(len(plan)):
        fam = plan.ood_family[i]
        if fam == "light":
            ood_distance = abs(math.log(plan.light_scale[i]))
        elif fam in ("yaw", "pitch"):
            ood_distance = float(dist_deg[i])
        else:
            ood_distance = float(dist_m[i])
        frames.append(
            {
                "name": _frame_name(i),
                "split": plan.split,
                "ood_family": fam,
                "level": float(plan.level[i]),
                "distance_m": float(dist_m[i]),
                "distance_deg": float(dist_deg[i]),
                "light_scale": float(plan.light_scale[i]),
                "ood_distance": ood_distance,
                "world_from_cam": plan.world_from_cam[i].tolist(),
            }
        )
    levels = sorted(set(plan.level.tolist()), key=list(plan.level).index) if cfg.split == "ood" else []
    return {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "complete": True,
        "config_hash": cfg.digest(),
        "generate_config": cfg.identity(),
        "scene": scene.config.to_dict(),
        "scene_params": scene.params.to_dict(),
        "family": scene.family,
        "split": cfg.split,
        "ood_family": cfg.ood,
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


def _check_existing(out: Path, cfg: GenerateConfig) -> bool:
    """True if ``out`` already holds this dataset (skip); raises if it holds something else."""
    if not out.exists():
        return False
    try:
        manifest = read_manifest(out)
    except (ValueError, FileNotFoundError) as exc:
        if cfg.overwrite:
            if out.is_dir() and not any(out.iterdir()):
                return False
            if out.is_dir() and (out / MANIFEST).is_file() or (out / IMAGES_DIR).is_dir():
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


def generate_dataset(cfg: GenerateConfig) -> Path:
    """Generate the dataset described by ``cfg`` into ``cfg.out``; returns the directory.

    With ``cfg.workers > 1`` worker processes are *spawned*: a script calling this must guard its
    entry point with ``if __name__ == "__main__":``.
    """
    if not isinstance(cfg, GenerateConfig):
        raise ValueError(f"generate_dataset needs a GenerateConfig, got {type(cfg).__name__}")
    from .registry import make_scene  # noqa: PLC0415

    out = Path(cfg.out)
    if _check_existing(out, cfg):
        return out
    scene = make_scene(cfg.scene_config())
    plan = plan_frames(cfg, scene)
    dist_m, dist_deg = distance_to_trajectory(plan.world_from_cam, scene.reference_trajectory())
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f"{out.name}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    try:
        (tmp / IMAGES_DIR).mkdir(parents=True)
        if cfg.depth:
            (tmp / DEPTH_DIR).mkdir()
        logger.info("generating %d %s frames of %s into %s", len(plan), cfg.split, cfg.family, out)
        _render_all(cfg, scene, plan, tmp)
        names = [_frame_name(i) for i in range(len(plan))]
        write_pose_file(
            tmp / POSES,
            names,
            plan.world_from_cam,
            header=f"synth_scenes {scene.family} split={cfg.split} config_hash={cfg.digest()}",
        )
        manifest = _manifest(cfg, scene, plan, dist_m, dist_deg)
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=1))  # completion marker: written last
        _publish(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if tmp.exists():  # a worker may still have been writing
            shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _publish(tmp: Path, out: Path) -> None:
    """Move the finished ``tmp`` directory to ``out`` (replacing an old dataset there)."""
    if not out.exists():
        os.replace(tmp, out)
        return
    old = out.parent / f"{out.name}.old-{os.getpid()}"
    if old.exists():
        shutil.rmtree(old)
    os.replace(out, old)
    try:
        os.replace(tmp, out)
    except BaseException:
        os.replace(old, out)
        raise
    shutil.rmtree(old, ignore_errors=True)
