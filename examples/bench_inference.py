"""Where the batched env's inference time goes, per core (prints JSON + Markdown).

    python examples/bench_inference.py [--repeats 7] [--out inference.json]

On one intra-op thread, with the bundled model as the env runs it (``fuse_backbone=True``), N = M = 32:

* the fp32 GEMM rate of the decoder's shape (1024 x 256 x 256 plus bias, ``torch.addmm``) against the
  machine's matmul peak (best of 2048^3 and 1024^3 products): how close the scoring's GEMMs run to it,
  and the scoring's floor per image (its FLOPs at that rate);
* ms per image of the backbone and of the scoring at batch 32 and 1;
* the same 32 images in one thread against two chunks of 16 in two threads (one intra-op thread
  each, as ``inference_threads=2`` runs them): how much the chunks slow each other down;
* the inference routes of the backbone (eager, folded, TorchScript, torch.compile, ONNX Runtime, OpenVINO):
  ``examples/bench_kernels.py``;
* each TensorFlow-"same" convolution of the backbone (its stride-2 layers) on the input it gets in a
  batch-32 step, as the twin runs it (depthwise: a zero tap, no copy; the stem: a zero-bordered buffer)
  against the same kernel on an ``F.pad`` copy of the input (timm's way), and whether the two give
  the same bits;
* the ImageNet normalisation of a block of images as the env's blocked backbone gets it (channels-last, the
  layout of permuted uint8 images) in :class:`reloc.backbones._Normalize` (rows of W pixels x 3
  channels) against ``(x - mean) / std`` broadcast per channel, and whether the two give the same bits.

Every measurement runs ``--repeats`` times in interleaved rounds; the median is reported.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from concurrent.futures import ThreadPoolExecutor

import gymnasium as gym
import torch
import torch.nn.functional as F
from torch.utils.flop_counter import FlopCounterMode

import envs  # noqa: F401  (registers CVAEReloc-v0)
from reloc import backbones
from reloc.io import atomic_write_json, check_output_file
from reloc.runtime import set_threads

logger = logging.getLogger("bench_inference")

N = M = 32
K = 32


def _median(times: list[float]) -> float:
    return sorted(times)[len(times) // 2]


def _rounds(fns: dict, repeats: int, per_call: float = 1.0, calls: int = 1) -> dict[str, float]:
    """Median over ``repeats`` interleaved rounds of each fn's time (seconds / ``per_call``)."""
    times: dict[str, list[float]] = {name: [] for name in fns}
    for fn in fns.values():
        fn()
    for _ in range(repeats):
        for name, fn in fns.items():
            t = time.perf_counter()
            for _ in range(calls):
                fn()
            times[name].append((time.perf_counter() - t) / calls / per_call)
    return {name: _median(v) for name, v in times.items()}


def gemm_rates(repeats: int) -> dict:
    """GFLOP/s of the decoder's hidden-layer GEMM and of the square matmul peak, one thread."""
    rows, h = 1024, 256
    a, w, b = torch.randn(rows, h), torch.randn(h, h), torch.randn(h)
    out = torch.empty(rows, h)
    sq = {n: (torch.randn(n, n), torch.randn(n, n)) for n in (1024, 2048)}
    t = _rounds(
        {
            "decoder": lambda: [torch.addmm(b, a, w.t(), out=out) for _ in range(20)],
            **{f"{n}^3": (lambda x=x, y=y: x @ y) for n, (x, y) in sq.items()},
        },
        repeats,
    )
    decoder = 20 * 2 * rows * h * h / t["decoder"] / 1e9
    peak = max(2 * n**3 / t[f"{n}^3"] / 1e9 for n in sq)
    return {"decoder_gemm_gflops": decoder, "matmul_peak_gflops": peak, "decoder_fraction_of_peak": decoder / peak}


@torch.no_grad()
def main(repeats: int = 7, out: str | None = None) -> dict:
    if out:
        check_output_file(out, "--out", suffix=".json")
    set_threads(1)
    env = gym.make("CVAEReloc-v0", n_samples=N, m_samples=M)
    model = env.unwrapped.model
    S = model.config.image_size
    x = torch.rand(K, 3, S, S, generator=torch.Generator().manual_seed(0)).contiguous(memory_format=torch.channels_last)
    feats = model.normalize_features(model.backbone(x))
    gens = [torch.Generator().manual_seed(i) for i in range(K)]

    def score(a: int, b: int):
        return model.epistemic_score(features=feats[a:b], n=N, m=M, generator=gens[a:b], return_samples=True)

    def both(a: int, b: int):
        f = model.normalize_features(model.backbone(x[a:b]))
        return model.epistemic_score(features=f, n=N, m=M, generator=gens[a:b], return_samples=True)

    result: dict = {"threads": 1, "n_samples": N, "m_samples": M, "batch": K, "repeats": repeats}
    result["gemm"] = gemm_rates(repeats)
    with FlopCounterMode(display=False) as fc:
        score(0, K)
    result["scoring_gflop_per_image"] = fc.get_total_flops() / K / 1e9

    alone = _rounds(
        {
            "backbone, batch 32": lambda: model.backbone(x),
            "scoring, batch 32": lambda: score(0, K),
        },
        repeats,
        per_call=K / 1000,
    )
    alone.update(
        _rounds(
            {"backbone, batch 1": lambda: model.backbone(x[:1]), "scoring, batch 1": lambda: score(0, 1)},
            repeats,
            per_call=1 / 1000,
            calls=8,
        )
    )
    result["ms_per_image_alone"] = alone
    result["scoring_floor_ms_per_image"] = (
        1000 * result["scoring_gflop_per_image"] / result["gemm"]["decoder_gemm_gflops"]
    )

    pool = ThreadPoolExecutor(1, initializer=torch.set_num_threads, initargs=(1,))

    def chunked(fn):
        def run():
            f = pool.submit(fn, K // 2, K)
            fn(0, K // 2)
            f.result()

        return run

    parallel = _rounds(
        {
            "backbone, 1 thread": lambda: model.backbone(x),
            "backbone, 2 chunk threads": chunked(lambda a, b: model.backbone(x[a:b])),
            "scoring, 1 thread": lambda: score(0, K),
            "scoring, 2 chunk threads": chunked(score),
            "both, 1 thread": lambda: both(0, K),
            "both, 2 chunk threads": chunked(both),
        },
        repeats,
        per_call=K / 1000,
    )
    pool.shutdown()
    result["ms_per_image_wall_chunks"] = parallel
    result["chunk_speedup"] = {
        part: parallel[f"{part}, 1 thread"] / parallel[f"{part}, 2 chunk threads"]
        for part in ("backbone", "scoring", "both")
    }

    result["same_padding_ms"] = same_padding(model.backbone, x, repeats)
    result["normalisation_ms"] = normalisation(model.backbone, x, repeats)
    env.close()
    result["markdown"] = markdown(result)
    if out:
        atomic_write_json(out, result)
    return result


def _padded_copy_conv(module: backbones._SamePaddedConv, x: torch.Tensor) -> torch.Tensor:
    """``module``'s convolution on an ``F.pad`` copy of ``x`` (timm's ``Conv2dSame``), the same kernel."""
    c = module.conv
    ph = backbones._same_padding(x.shape[-2], c.weight.shape[-2], c.stride[0], c.dilation[0])
    pw = backbones._same_padding(x.shape[-1], c.weight.shape[-1], c.stride[1], c.dilation[1])
    xp = F.pad(x, (pw // 2, pw - pw // 2, ph // 2, ph - ph // 2))
    return F.conv2d(xp, c.weight, c.bias, c.stride, 0, c.dilation, c.groups)


def same_padding(backbone: torch.nn.Module, x: torch.Tensor, repeats: int) -> dict:
    """ms per call of each same-padded convolution on the input it gets from ``backbone(x)``."""
    first: dict[str, tuple[torch.nn.Module, torch.Tensor]] = {}

    def record(name: str):
        def hook(module, args) -> None:  # returns None: the input is left as it is
            first.setdefault(name, (module, args[0]))  # a blocked layer runs once per block: its first block

        return hook

    handles = [
        m.register_forward_pre_hook(record(name))
        for name, m in backbone.named_modules()
        if isinstance(m, backbones._SamePaddedConv)
    ]
    try:
        backbone(x)
    finally:
        for h in handles:
            h.remove()
    out = {}
    for m, xi in first.values():
        c = m.conv
        key = f"{tuple(xi.shape)} k{c.weight.shape[-1]} s{c.stride[0]} groups {c.groups}"
        t = _rounds(
            {"twin": lambda m=m, xi=xi: m(xi), "F.pad copy": lambda m=m, xi=xi: _padded_copy_conv(m, xi)},
            repeats,
            per_call=1 / 1000,
            calls=5,
        )
        out[key] = {
            **t,
            "copy / twin": t["F.pad copy"] / t["twin"],
            "same bits": bool(torch.equal(m(xi), _padded_copy_conv(m, xi))),
        }
    return out


def normalisation(backbone: torch.nn.Module, x: torch.Tensor, repeats: int) -> dict:
    """ms per call of the backbone's normalisation on the input it gets from ``backbone(x)`` (a blocked
    backbone's first block) against the per-channel broadcast formula."""
    norm = next(m for m in backbone.modules() if isinstance(m, backbones._Normalize))
    first: list[torch.Tensor] = []

    def hook(module, args) -> None:  # returns None: the input is left as it is
        if not first:  # a blocked backbone normalises once per block: its first block
            first.append(args[0])

    handle = norm.register_forward_pre_hook(hook)
    try:
        backbone(x)
    finally:
        handle.remove()
    xi = first[0]

    def broadcast():
        return (xi - norm.mean) / norm.std

    t = _rounds({"rows": lambda: norm(xi), "per-channel broadcast": broadcast}, repeats, per_call=1 / 1000, calls=5)
    return {
        "input": list(xi.shape),
        "channels_last": xi.is_contiguous(memory_format=torch.channels_last),
        **t,
        "broadcast / rows": t["per-channel broadcast"] / t["rows"],
        "same bits": bool(torch.equal(norm(xi), broadcast())),
    }


def markdown(r: dict) -> str:
    g = r["gemm"]
    a, c = r["ms_per_image_alone"], r["ms_per_image_wall_chunks"]
    lines = [
        f"One intra-op thread, N = M = {r['n_samples']}, medians of {r['repeats']} interleaved rounds",
        "",
        f"Decoder GEMM (1024 x 256 x 256): {g['decoder_gemm_gflops']:.0f} GFLOP/s = "
        f"{100 * g['decoder_fraction_of_peak']:.0f} % of the matmul peak {g['matmul_peak_gflops']:.0f}; scoring "
        f"{r['scoring_gflop_per_image']:.2f} GFLOP/image -> floor {r['scoring_floor_ms_per_image']:.2f} ms/image "
        f"at that rate, measured {a['scoring, batch 32']:.2f} at batch 32 and {a['scoring, batch 1']:.2f} at batch 1; "
        f"backbone {a['backbone, batch 32']:.2f} / {a['backbone, batch 1']:.2f} ms/image",
        "",
        "| 32 images, wall ms per image | 1 thread | 2 chunk threads | speedup |",
        "|---|---|---|---|",
    ]
    for part in ("backbone", "scoring", "both"):
        lines.append(
            f"| {part} | {c[f'{part}, 1 thread']:.2f} | {c[f'{part}, 2 chunk threads']:.2f} | "
            f"{r['chunk_speedup'][part]:.2f}x |"
        )
    lines += [
        "",
        "| same-padded convolution (input, kernel) | twin ms | F.pad copy ms | copy / twin | same bits |",
        "|---|---|---|---|---|",
    ]
    for key, t in r["same_padding_ms"].items():
        lines.append(
            f"| {key} | {t['twin']:.3f} | {t['F.pad copy']:.3f} | {t['copy / twin']:.2f}x | {t['same bits']} |"
        )
    n = r["normalisation_ms"]
    lines.append(
        f"\nNormalisation of {tuple(n['input'])} (channels-last: {n['channels_last']}): rows {n['rows']:.3f} ms, "
        f"per-channel broadcast {n['per-channel broadcast']:.3f} ms ({n['broadcast / rows']:.2f}x), "
        f"same bits: {n['same bits']}"
    )
    return "\n".join(lines)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=7, help="interleaved rounds (median reported)")
    ap.add_argument("--out", help="also write the JSON here")
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s"
    )
    try:
        res = main(args.repeats, args.out)
    except ValueError as e:  # a bad --out
        ap.exit(2, f"bench_inference.py: error: {e}\n")
    print(json.dumps({k: v for k, v in res.items() if k != "markdown"}, indent=1))
    print(res["markdown"])
