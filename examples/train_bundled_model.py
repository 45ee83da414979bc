"""Rebuild the model bundled with the environment: ``envs/assets/corridor_cvae.pt`` (+ ``.json``).

    python examples/train_bundled_model.py [--out envs/assets] [--seed 0]

Renders the mapped trajectory of the default corridor, trains the ``cpu`` preset CVAE on the frozen
backbone's features (the ImageNet EfficientNet-Lite0 of its package: the backbone is rebuilt from the
installed weights, not stored, so the file stays a few MB), calibrates the "confident" uncertainty
level on held-out mapped-trajectory views and records config, seeds, timings and diagnostics in the
JSON next to the checkpoint.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from reloc import CVAE, get_preset
from reloc.io import atomic_write_json, check_output_dir
from reloc.runtime import extract_features, set_threads
from reloc.training import train_model
from synth_scenes import get_renderer, make_scene

logger = logging.getLogger("train_bundled_model")


@dataclass(frozen=True)
class BundleConfig:
    out: str = "envs/assets"
    name: str = "corridor_cvae"
    family: str = "corridor"
    scene_params: dict = field(default_factory=lambda: {"landmarks": 0})
    scene_seed: int = 0
    lighting: str = "default"
    image_size: int = 128
    yfov_deg: float = 70.0
    train_frames: int = 1500
    calib_frames: int = 200
    seed: int = 0
    preset: str = "cpu"
    train_overrides: dict = field(default_factory=dict)


def main(cfg: BundleConfig) -> Path:
    out = check_output_dir(cfg.out, "bundle folder")
    set_threads()
    t0 = time.perf_counter()
    scene = make_scene(cfg.family, seed=cfg.scene_seed, lighting=cfg.lighting, **cfg.scene_params)
    renderer = get_renderer(cfg.image_size, cfg.image_size, cfg.yfov_deg)
    rng = np.random.default_rng(cfg.seed)
    train_T = scene.mapped_trajectory(cfg.train_frames, rng)
    calib_T = scene.test_poses(cfg.calib_frames, rng)
    train_img = renderer.render_many(scene, train_T)
    calib_img = renderer.render_many(scene, calib_T)
    t_render = time.perf_counter() - t0
    preset = get_preset(cfg.preset)
    tcfg = preset.train.replace(seed=cfg.seed, **cfg.train_overrides)
    mcfg = preset.model.replace(image_size=cfg.image_size, resize_shorter=cfg.image_size)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        model = CVAE(mcfg)
    raw = extract_features(model, train_img)
    result = train_model(model, torch.as_tensor(train_T), raw_features=raw, cfg=tcfg, progress=True)
    g = torch.Generator().manual_seed(cfg.seed + 1000)
    u = -model.epistemic_score(features=model.features(calib_img, batch_size=64), n=32, m=32, generator=g).numpy()
    reference = {
        "p50_mapped": float(np.percentile(u, 50)),
        "p90_mapped": float(np.percentile(u, 90)),
        "mean_mapped": float(u.mean()),
        "n": int(len(u)),
        "n_samples": 32,
        "m_samples": 32,
    }
    scene_config = {
        "family": cfg.family,
        "params": dict(cfg.scene_params),
        "seed": cfg.scene_seed,
        "lighting": cfg.lighting,
    }
    record = {
        "command": "python examples/train_bundled_model.py " + " ".join(sys.argv[1:]),
        "bundle_config": dataclasses.asdict(cfg),
        "scene_config": scene_config,
        "image_size": cfg.image_size,
        "yfov_deg": cfg.yfov_deg,
        "preset": cfg.preset,
        "train_config": tcfg.to_dict(),
        "model_config": mcfg.to_dict(),
        "uncertainty_reference": reference,
        "final_diagnostics": result.final,
        "collapsed": result.collapsed,
        "ms_per_iter": result.ms_per_iter,
        "render_seconds": t_render,
        "feature_seconds": result.feature_seconds,
        "train_seconds": result.seconds,
        "torch": str(torch.__version__),
    }
    ckpt = model.save(out / f"{cfg.name}.pt", meta={**record, "method": "cvae"})
    atomic_write_json(out / f"{cfg.name}.json", record)
    logger.info(
        "bundled model: %s (%.0f s total, KL %.2f, z-sens %.2f m, %.1f MB)",
        ckpt,
        time.perf_counter() - t0,
        result.final["kl"],
        result.final["z_sensitivity_m"],
        ckpt.stat().st_size / 1e6,
    )
    return ckpt


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=BundleConfig.out)
    p.add_argument("--seed", type=int, default=BundleConfig.seed)
    p.add_argument("--landmarks", type=int, default=0)
    p.add_argument("--free-bits", type=float)
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    over = {} if args.free_bits is None else {"free_bits": args.free_bits}
    print(
        main(
            BundleConfig(out=args.out, seed=args.seed, scene_params={"landmarks": args.landmarks}, train_overrides=over)
        )
    )
