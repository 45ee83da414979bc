"""Training of the pose regressors (BPN, RVL, HR-APR) with the CVAE's setup (METHOD.md §3, §7).

    result = train_regressor(model, world_from_cam, images=images, cfg=TrainConfig(...))

Same objective as the CVAE's reconstruction term without z: the Lie-algebra Gaussian NLL with the
learned homoscedastic 6x6 Sigma; same AdamW (lr, decoupled weight decay), batch size, iterations,
lr schedule, gradient clipping, augmentation and feature caching as :func:`reloc.train.train_cvae`
(the KL-related fields of :class:`~reloc.config.TrainConfig` do not apply). Dropout masks (BPN)
and pixel masks (RVL) are drawn from the training generators, so a seed fixes the whole run.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import numpy as np
import torch
from tqdm.auto import tqdm

from reloc.config import TrainConfig
from reloc.geometry import rotation_error_deg, translation_error
from reloc.noise import DOF_NAMES
from reloc.train import TrainResult, extract_features, finish_training, make_optimizer, optimizer_step, training_poses

logger = logging.getLogger(__name__)

__all__ = ["train_regressor"]


def _take(images, idx: torch.Tensor):
    return images[idx.cpu().numpy()] if isinstance(images, np.ndarray) else images[idx.cpu()]


@torch.no_grad()
def _dropped_feature_bank(
    model, images, generator: torch.Generator, batch_size: int = 64, progress: bool = False
) -> torch.Tensor:
    """RVL with a frozen backbone: raw features of ``model.train_masks`` pixel-dropped copies. -> (K, N, F)."""
    out = []
    for i in tqdm(range(0, len(images), batch_size), desc="masked features", disable=not progress, leave=False):
        out.append(model.dropped_raw_features(images[i : i + batch_size], model.train_masks, generator=generator))
    return torch.cat(out).transpose(0, 1).contiguous()


def train_regressor(
    model,
    world_from_cam,
    *,
    images=None,
    raw_features: torch.Tensor | None = None,
    cfg: TrainConfig | None = None,
    progress: bool = True,
    callback: Callable[[int, dict], None] | None = None,
) -> TrainResult:
    """Minimise the Lie-algebra Gaussian NLL of a :class:`~reloc.baselines.regressor.PoseRegressor`.

    world_from_cam: (N, 4, 4) training poses. images: uint8 (N, H, W, 3) (or float (N, 3, H, W));
    raw_features: precomputed backbone outputs (N, F) for a frozen backbone (not for RVL, whose
    inputs are pixel-dropped). The model is trained in place on its current device; the history
    records the NLL, the learned sigma per dof and the median training error (dropout off).
    """
    from reloc.augment import augment_batch

    cfg = cfg or TrainConfig()
    device = model.device
    poses = training_poses(world_from_cam, device)
    N = poses.shape[0]
    pixel_dropout = getattr(model, "pixel_dropout", 0.0) > 0
    if images is None and raw_features is None:
        raise ValueError("pass images or raw_features")
    if pixel_dropout and images is None:
        raise ValueError("RVL trains with dropout on the input pixels: pass images, not raw_features")
    if images is not None and len(images) != N:
        raise ValueError(f"got {len(images)} images for {N} poses")
    use_cache = cfg.cache_features or (raw_features is not None and not pixel_dropout)
    if use_cache and not model.config.freeze_backbone:
        raise ValueError("cached features need a frozen backbone (ModelConfig.freeze_backbone=True)")

    gen_cpu = torch.Generator().manual_seed(cfg.seed)
    gen_dev = torch.Generator(device=device).manual_seed(cfg.seed + 1)
    t0 = time.perf_counter()
    raw = None  # (N, F), or (K, N, F) for RVL's cached masked copies
    if use_cache:
        if pixel_dropout:
            raw = _dropped_feature_bank(model, images, gen_dev, progress=progress)
            stats_raw = raw.reshape(-1, raw.shape[-1])
        else:
            raw = (
                raw_features.to(device)
                if raw_features is not None
                else extract_features(model, images, progress=progress)
            )
            if raw.shape[0] != N:
                raise ValueError(f"got {raw.shape[0]} feature rows for {N} poses")
            stats_raw = raw
    else:
        sub = images[: min(N, 512)]
        stats_raw = (
            model.dropped_raw_features(sub, 1, generator=gen_dev)[:, 0]
            if pixel_dropout
            else extract_features(model, sub, progress=False)
        )
    feature_seconds = time.perf_counter() - t0
    model.fit_data_stats(poses, stats_raw.detach())
    feats_all = model.normalize_features(raw) if raw is not None else None

    diag_idx = torch.randperm(N, generator=torch.Generator().manual_seed(cfg.seed + 2))[: min(N, 256)].to(device)

    def diag_features() -> torch.Tensor:
        if feats_all is not None:
            return feats_all[0][diag_idx] if feats_all.dim() == 3 else feats_all[diag_idx]
        with torch.no_grad():
            model.eval()
            f = model.features(_take(images, diag_idx))
            model.train()
            return f

    params, opt, sched = make_optimizer(model, cfg)
    model.train()

    result = TrainResult(feature_seconds=feature_seconds)
    t_train = time.perf_counter()
    bar = tqdm(range(cfg.iterations), desc=f"train {model.kind}", disable=not progress, leave=False)
    for it in bar:
        idx = torch.randint(N, (cfg.batch_size,), generator=gen_cpu)
        if feats_all is not None and feats_all.dim() == 3:  # RVL, cached masked copies: one per pair
            k = torch.randint(feats_all.shape[0], (cfg.batch_size,), generator=gen_cpu)
            feats = feats_all[k.to(device), idx.to(device)]
        elif feats_all is not None:
            feats = feats_all[idx.to(device)]
        else:
            batch = _take(images, idx)
            x = (
                augment_batch(batch, model.config.image_size, model.config.resize_shorter, device, gen_cpu)
                if cfg.augment
                else model.preprocess(batch)
            )
            if pixel_dropout:
                x = model.drop_pixels(x, gen_dev)
            feats = model.normalize_features(model.backbone(x))
        nll = model.nll(feats, poses[idx.to(device)], gen_dev).mean()
        optimizer_step(nll, params, opt, sched, cfg, it)
        if (it + 1) % cfg.log_every == 0 or it + 1 == cfg.iterations:
            model.eval()
            with torch.no_grad():
                y_hat = model.predict_poses(features=diag_features())
                t_med = float(translation_error(y_hat, poses[diag_idx]).median())
                r_med = float(rotation_error_deg(y_hat, poses[diag_idx]).median())
                sigma = model.noise.sigma_per_dof()
            model.train()
            rec = {
                "iteration": it + 1,
                "loss": float(nll.detach()),
                "nll": float(nll.detach()),
                "lr": sched.get_last_lr()[0],
                "train_median_translation_m": t_med,
                "train_median_rotation_deg": r_med,
                "sigma": {n: float(s) for n, s in zip(DOF_NAMES, sigma)},
            }
            result.history.append(rec)
            bar.set_postfix(nll=f"{rec['nll']:.2f}", t=f"{t_med:.3f}m")
            logger.info(
                "%s it %d nll %.3f train median %.3f m / %.2f deg", model.kind, it + 1, rec["nll"], t_med, r_med
            )
            if callback is not None:
                callback(it + 1, rec)
    finish_training(model, result, t_train, cfg)
    return result
