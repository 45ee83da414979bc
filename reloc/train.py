"""Training of the CVAE ELBO (METHOD.md §3) with diagnostics, and the ``reloc train`` stage.

result = train_cvae(model, world_from_cam, images=images, cfg=TrainConfig(...))
path = main(TrainRunConfig(data="outputs/corridor/train", out="outputs/model.pt", preset="cpu"))
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from reloc.config import ModelConfig, TrainConfig, get_preset
from reloc.diagnostics import check_collapse, latent_diagnostics

logger = logging.getLogger(__name__)

__all__ = [
    "train_cvae",
    "extract_features",
    "TrainResult",
    "training_poses",
    "make_optimizer",
    "optimizer_step",
    "finish_training",
    "TrainRunConfig",
    "main",
    "pick_device",
    "set_threads",
]


def pick_device(device: str | None = "auto") -> torch.device:
    """Entry points only: 'auto' -> cuda when available, else cpu."""
    if device in (None, "auto"):
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


def set_threads(n: int | None = None) -> None:
    """Use all cores (or ``n``) for intra-op parallelism; CPU only."""
    n = n or int(os.environ.get("CVAE_RELOC_THREADS", 0)) or (os.cpu_count() or 1)
    torch.set_num_threads(max(1, n))


@torch.no_grad()
def extract_features(model, images, batch_size: int = 64, progress: bool = False) -> torch.Tensor:
    """Raw (un-normalised) backbone features of a whole image array, in eval mode. -> (N, F)."""
    was_training = model.backbone.training
    model.backbone.eval()
    out = []
    for i in tqdm(range(0, len(images), batch_size), desc="features", disable=not progress, leave=False):
        out.append(model.raw_features(images[i : i + batch_size]))
    model.backbone.train(was_training)
    return torch.cat(out)


@dataclass
class TrainResult:
    history: list[dict] = field(default_factory=list)
    final: dict = field(default_factory=dict)
    seconds: float = 0.0
    ms_per_iter: float = 0.0
    feature_seconds: float = 0.0
    collapsed: bool = False

    def to_dict(self) -> dict:
        return {
            "history": self.history,
            "final": self.final,
            "seconds": self.seconds,
            "ms_per_iter": self.ms_per_iter,
            "feature_seconds": self.feature_seconds,
            "collapsed": self.collapsed,
        }


def _lr_lambda(cfg: TrainConfig) -> Callable[[int], float]:
    if cfg.lr_schedule == "cosine":
        return lambda it: 0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(it, cfg.iterations) / cfg.iterations))
    return lambda it: 1.0


def training_poses(world_from_cam, device: torch.device) -> torch.Tensor:
    """Validated (N, 4, 4) float32 training poses on ``device``."""
    poses = torch.as_tensor(
        np.asarray(world_from_cam) if not isinstance(world_from_cam, torch.Tensor) else world_from_cam
    )
    if poses.dim() != 3 or poses.shape[-2:] != (4, 4):
        raise ValueError(f"world_from_cam must have shape (N, 4, 4), got {tuple(poses.shape)}")
    if not torch.isfinite(poses).all():
        raise ValueError("training poses contain NaN or inf")
    return poses.to(device, torch.float32)


def make_optimizer(model, cfg: TrainConfig):
    """AdamW (decoupled weight decay) over the trainable parameters and the lr schedule. -> (params, opt, sched)."""
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    return params, opt, torch.optim.lr_scheduler.LambdaLR(opt, _lr_lambda(cfg))


def optimizer_step(loss: torch.Tensor, params, opt, sched, cfg: TrainConfig, it: int) -> None:
    """One step: non-finite check, backward, optional gradient clipping, AdamW and schedule."""
    if not torch.isfinite(loss):
        raise RuntimeError(
            f"non-finite loss at iteration {it} ({loss.item()}); lower the learning rate or enable grad_clip"
        )
    opt.zero_grad(set_to_none=True)
    loss.backward()
    if cfg.grad_clip:
        torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip)
    opt.step()
    sched.step()


def finish_training(model, result: TrainResult, t_train: float, cfg: TrainConfig) -> None:
    """End of a training loop started at ``t_train`` (``time.perf_counter()``): record the time and
    ms per iteration and the last history record as ``result.final``; leave ``model`` in eval mode."""
    result.seconds = time.perf_counter() - t_train
    result.ms_per_iter = 1000 * result.seconds / cfg.iterations
    model.eval()
    result.final = result.history[-1] if result.history else {}


def train_cvae(
    model,
    world_from_cam,
    *,
    images=None,
    raw_features: torch.Tensor | None = None,
    cfg: TrainConfig | None = None,
    progress: bool = True,
    callback: Callable[[int, dict], None] | None = None,
) -> TrainResult:
    """Maximise the ELBO on (image, pose) pairs.

    world_from_cam: (N, 4, 4) training poses. images: uint8 (N, H, W, 3) (or float (N, 3, H, W));
    raw_features: precomputed backbone outputs (N, F) for a frozen backbone (skips the backbone).
    The model is trained in place on its current device.
    """
    from reloc.augment import augment_batch

    cfg = cfg or TrainConfig()
    device = model.device
    poses = training_poses(world_from_cam, device)
    N = poses.shape[0]
    if images is None and raw_features is None:
        raise ValueError("pass images or raw_features")
    if images is not None and len(images) != N:
        raise ValueError(f"got {len(images)} images for {N} poses")
    use_cache = cfg.cache_features or raw_features is not None
    if use_cache and not model.config.freeze_backbone:
        raise ValueError("cached features need a frozen backbone (ModelConfig.freeze_backbone=True)")

    t0 = time.perf_counter()
    if use_cache:
        raw = (
            raw_features.to(device) if raw_features is not None else extract_features(model, images, progress=progress)
        )
        if raw.shape[0] != N:
            raise ValueError(f"got {raw.shape[0]} feature rows for {N} poses")
        stats_raw = raw
    else:
        stats_raw = extract_features(model, images[: min(N, 512)], progress=False)
    feature_seconds = time.perf_counter() - t0
    model.fit_data_stats(poses, stats_raw)
    feats_all = model.normalize_features(raw) if use_cache else None

    gen_cpu = torch.Generator().manual_seed(cfg.seed)
    gen_dev = torch.Generator(device=device).manual_seed(cfg.seed + 1)
    diag_idx = torch.randperm(N, generator=torch.Generator().manual_seed(cfg.seed + 2))[: min(N, 256)].to(device)
    diag_gen_seed = cfg.seed + 3

    params, opt, sched = make_optimizer(model, cfg)
    model.train()

    def diag_features() -> torch.Tensor:
        if feats_all is not None:
            return feats_all[diag_idx]
        with torch.no_grad():
            was = model.training
            model.eval()
            f = model.features(
                images[diag_idx.cpu().numpy()] if isinstance(images, np.ndarray) else images[diag_idx.cpu()]
            )
            model.train(was)
            return f

    result = TrainResult(feature_seconds=feature_seconds)
    t_train = time.perf_counter()
    bar = tqdm(range(cfg.iterations), desc="train", disable=not progress, leave=False)
    for it in bar:
        idx = torch.randint(N, (cfg.batch_size,), generator=gen_cpu)
        if feats_all is not None:
            feats = feats_all[idx.to(device)]
        else:
            batch = images[idx.numpy()] if isinstance(images, np.ndarray) else images[idx]
            x = (
                augment_batch(batch, model.config.image_size, model.config.resize_shorter, device, gen_cpu)
                if cfg.augment
                else model.preprocess(batch)
            )
            feats = model.normalize_features(model.backbone(x))
        terms = model.elbo_terms(feats, poses[idx.to(device)], cfg.mc_samples, gen_dev)
        recon, kl = terms["recon"].mean(), terms["kl"].mean()
        beta = cfg.kl_weight(it)
        kl_term = torch.clamp(kl, min=cfg.free_bits) if cfg.free_bits > 0 else kl  # free bits on the batch-mean KL
        loss = -(recon - beta * kl_term)
        optimizer_step(loss, params, opt, sched, cfg, it)
        if (it + 1) % cfg.log_every == 0 or it + 1 == cfg.iterations:
            model.eval()
            d = latent_diagnostics(
                model,
                diag_features(),
                poses[diag_idx],
                generator=torch.Generator(device=device).manual_seed(diag_gen_seed),
            )
            model.train()
            rec = {
                "iteration": it + 1,
                "beta": beta,
                "loss": float(loss.detach()),
                "recon": float(recon.detach()),
                "kl_batch": float(kl.detach()),
                "elbo": float((recon - kl).detach()),
                "lr": sched.get_last_lr()[0],
                **d,
            }
            result.history.append(rec)
            bar.set_postfix(elbo=f"{rec['elbo']:.2f}", kl=f"{d['kl']:.2f}", zsens=f"{d['z_sensitivity_m']:.3f}")
            logger.info(
                "it %d beta %.2f recon %.3f KL %.3f (per dim %s) z-sens %.3f m / %.2f deg sigma_t %s",
                it + 1,
                beta,
                float(recon.detach()),
                d["kl"],
                [round(v, 3) for v in d["kl_per_dim"]],
                d["z_sensitivity_m"],
                d["z_sensitivity_deg"],
                [round(d["sigma"][k], 3) for k in ("tx", "ty", "tz")],
            )
            if callback is not None:
                callback(it + 1, rec)
    finish_training(model, result, t_train, cfg)
    result.collapsed = check_collapse(result.final) if result.final else False
    return result


# ----------------------------------------------------------------------------------------------
# the `reloc train` stage


@dataclass(frozen=True)
class TrainRunConfig:
    """Train a CVAE on a synth_scenes dataset directory and write a checkpoint."""

    data: str
    out: str = "outputs/model.pt"
    preset: str = "cpu"
    model_overrides: dict = field(default_factory=dict)
    train_overrides: dict = field(default_factory=dict)
    device: str = "auto"
    progress: bool = True


def main(run: TrainRunConfig) -> Path:
    from reloc.model import CVAE
    from synth_scenes import load_dataset

    set_threads()
    preset = get_preset(run.preset)
    mcfg: ModelConfig = preset.model.replace(**run.model_overrides)
    tcfg: TrainConfig = preset.train.replace(**run.train_overrides)
    device = pick_device(run.device)
    ds = load_dataset(run.data)
    logger.info("training %s CVAE on %d frames of %s (%s)", run.preset, len(ds.images), run.data, device)
    with torch.random.fork_rng(devices=[]):  # MLP initialisation drawn from the training seed
        torch.manual_seed(tcfg.seed)
        model = CVAE(mcfg)
    model = model.to(device)
    result = train_cvae(model, torch.as_tensor(ds.world_from_cam), images=ds.images, cfg=tcfg, progress=run.progress)
    out = Path(run.out)
    meta = {
        "train_config": tcfg.to_dict(),
        "preset": run.preset,
        "data": str(run.data),
        "scene_config": getattr(ds, "scene_config", None) and _jsonable(ds.scene_config),
        "final_diagnostics": result.final,
        "ms_per_iter": result.ms_per_iter,
        "collapsed": result.collapsed,
    }
    model.save(out, meta=meta)
    hist = out.with_suffix(".history.json")
    tmp = hist.with_suffix(".tmp")
    tmp.write_text(json.dumps(result.to_dict(), indent=1))
    os.replace(tmp, hist)
    logger.info("wrote %s and %s (%.1f ms/iter)", out, hist, result.ms_per_iter)
    return out


def _jsonable(x: Any) -> Any:
    try:
        json.dumps(x)
        return x
    except TypeError:
        if hasattr(x, "to_dict"):
            return x.to_dict()
        import dataclasses

        if dataclasses.is_dataclass(x):
            return json.loads(json.dumps(dataclasses.asdict(x), default=str))
        return str(x)
