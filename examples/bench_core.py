"""Core speed benchmark (prints JSON): CVAE training ms/iteration and scoring ms/image.

    python examples/bench_core.py [--preset cpu] [--iterations 200] [--images 64]

Training uses cached frozen-backbone features (the ``cpu`` preset's path); scoring times
``epistemic_score`` at N = M = 32 and 100, with the per-image decoder cache (the default path)
and without it (the decoder evaluated on concat(feature, z) for every sample, for comparison),
plus the backbone's cost per image. Timings are wall-clock on this machine's threads.
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from reloc import CVAE, get_preset
from reloc.geometry import se3_exp
from reloc.noise import se3_residual
from reloc.rng import randn
from reloc.runtime import set_threads
from reloc.training import train_model


def main(preset: str = "cpu", iterations: int = 200, images: int = 64, image_size: int | None = None) -> dict:
    set_threads()
    p = get_preset(preset)
    mcfg = p.model if image_size is None else p.model.replace(image_size=image_size, resize_shorter=image_size)
    torch.manual_seed(0)
    model = CVAE(mcfg)
    N = 1000
    poses = se3_exp(torch.randn(N, 6, generator=torch.Generator().manual_seed(0)) * 0.5)
    raw = torch.randn(N, model.feature_dim, generator=torch.Generator().manual_seed(1))
    res = train_model(
        model, poses, raw_features=raw, cfg=p.train.replace(iterations=iterations, log_every=iterations), progress=False
    )
    out = {
        "preset": preset,
        "threads": torch.get_num_threads(),
        "train_ms_per_iter": res.ms_per_iter,
        "train_batch": p.train.batch_size,
        "train_mc_samples": p.train.mc_samples,
        "hidden": mcfg.hidden_dim,
        "image_size": mcfg.image_size,
    }
    imgs = torch.randint(0, 255, (images, mcfg.image_size, mcfg.image_size, 3), dtype=torch.uint8).numpy()
    model.eval()
    with torch.no_grad():
        model.features(imgs[:8])
        t = time.perf_counter()
        feats = model.features(imgs, batch_size=32)
        out["backbone_ms_per_image"] = 1000 * (time.perf_counter() - t) / images
    g = torch.Generator().manual_seed(0)
    for nm in (32, 100):
        b = images if nm == 32 else max(4, images // 8)
        f = feats[:b]
        model.epistemic_score(features=f[:2], n=nm, m=nm, generator=g)
        t = time.perf_counter()
        model.epistemic_score(features=f, n=nm, m=nm, generator=g)
        out[f"score_ms_per_image_N=M={nm}"] = 1000 * (time.perf_counter() - t) / b
        # the same computation without the per-image cache of the decoder's first layer and skip
        with torch.no_grad():
            t = time.perf_counter()
            y = model.sample_poses(features=f, n=nm, generator=g)
            q = model.encode(y, f)
            eps = randn((b, nm, nm, model.config.latent_dim), like=f, generator=g)
            z = q.rsample(eps).reshape(b, nm * nm, -1)
            inp = torch.cat([f[:, None].expand(b, nm * nm, -1), z], -1)
            y_hat = model.output_to_pose(model.decoder(inp)).reshape(b, nm, nm, 4, 4)
            model.noise.log_prob(se3_residual(y_hat, y[:, :, None]))
            out[f"score_ms_per_image_N=M={nm}_no_cache"] = 1000 * (time.perf_counter() - t) / b
        out[f"cache_speedup_N=M={nm}"] = (
            out[f"score_ms_per_image_N=M={nm}_no_cache"] / out[f"score_ms_per_image_N=M={nm}"]
        )
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--images", type=int, default=64)
    a = ap.parse_args()
    print(json.dumps(main(a.preset, a.iterations, a.images), indent=1))
