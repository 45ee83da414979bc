"""EfficientNet-Lite0's features through each inference route, side by side in one run (prints a table).

    python examples/bench_kernels.py [--batches 1 4 16 32 64] [--rounds 7] [--no-compile]
        [--out docs/results/perf/kernels.json] [--md docs/results/perf/kernels.md]

The env's frozen backbone (the bundled model: ImageNet EfficientNet-Lite0, 128 px, channels-last float
input as ``prepare_images`` gives it) on one intra-op thread, through:

* ``eager``: the module as trained (what the training and benchmark stages run);
* ``BN folded``: every BatchNorm folded into its convolution, timm's padded-copy "same" convolutions kept
  (:func:`reloc.backbones.fuse_for_inference` with ``same_padding=False``);
* ``BN folded + same-pad``: also the same-padded convolutions without a padded copy (the default);
* ``+ blocked`` variants: the high-resolution layers in blocks of images (:func:`reloc.backbones.block_for_inference`);
* ``+ oneDNN act`` (where the operator exists): each stride-1 convolution's activation inside its kernel
  (``torch.ops.mkldnn._convolution_pointwise``, a private op that ``reloc.backbones`` used to call);
* ``jit freeze``: ``torch.jit.optimize_for_inference(torch.jit.freeze(torch.jit.trace(eager)))``;
* ``torch.compile``: inductor with ``freezing`` on, one static-shape compile per batch size (compile time
  and any error recorded; ``--no-compile`` skips it);
* ``onnxruntime`` / ``openvino``: the eager module exported (ONNX, opset 17) / converted, fp32, one thread;
  only where the package imports (neither is a dependency: ``pip install onnx onnxruntime openvino``).

Each round times every route at every batch size once, in an interleaved order; a route's ratio to the
fastest is taken within each round (so load on the machine cancels), and the median and the spread
(min-max) over ``--rounds`` rounds are reported. Each route's features are compared to ``eager``'s
(relative max error, as :data:`reloc.backbones.FUSE_RTOL` measures it).
"""

from __future__ import annotations

import argparse
import copy
import json
import logging
import os
import platform
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from pathlib import Path

import torch

from reloc import backbones
from reloc.io import atomic_write_json, atomic_write_text, check_output_file
from reloc.runtime import set_threads

logger = logging.getLogger("bench_kernels")

IMAGE_SIZE = 128  # the bundled model's input (envs/assets/corridor_cvae.json)


def _median(v: list[float]) -> float:
    s = sorted(v)
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def _images(batch: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(batch)
    return torch.rand(batch, 3, IMAGE_SIZE, IMAGE_SIZE, generator=g).contiguous(memory_format=torch.channels_last)


def _rel(out: torch.Tensor, ref: torch.Tensor) -> float:
    return float((out - ref).abs().max() / ref.abs().max().clamp_min(1e-12))


class _ConvAct(torch.nn.Module):
    """A zero-padded Conv2d and the ReLU / ReLU6 after it in one oneDNN kernel: the private operator
    ``torch.ops.mkldnn._convolution_pointwise`` (what torch.compile emits for the pattern), which
    :mod:`reloc.backbones` no longer calls; kept here only to measure it."""

    def __init__(self, conv: torch.nn.Conv2d, post: tuple[str, list[float]]) -> None:
        super().__init__()
        self.conv, self.post = conv, post

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        c = self.conv
        return torch.ops.mkldnn._convolution_pointwise(
            x, c.weight, c.bias, list(c.padding), list(c.stride), list(c.dilation), c.groups, *self.post, ""
        )


def onednn_activations(twin: torch.nn.Module) -> torch.nn.Module | None:
    """A copy of ``twin`` with each (zero-padded Conv2d, ReLU / ReLU6) pair of a parent in :class:`_ConvAct`
    (the same-padded stride-2 layers stay as they are); None where the operator is missing."""
    if not (torch.backends.mkldnn.is_available() and hasattr(torch.ops.mkldnn, "_convolution_pointwise")):
        return None
    twin = copy.deepcopy(twin)
    for parent in list(twin.modules()):
        names = [n for n, m in parent._modules.items() if not isinstance(m, torch.nn.Identity)]
        for a, b in zip(names[:-1], names[1:]):
            conv, act = parent._modules[a], parent._modules[b]
            if type(conv) is not torch.nn.Conv2d or conv.padding_mode != "zeros" or isinstance(conv.padding, str):
                continue
            if isinstance(act, torch.nn.ReLU):
                post = ("relu", [])
            elif isinstance(act, torch.nn.Hardtanh):
                post = ("hardtanh", [float(act.min_val), float(act.max_val)])
            else:
                continue
            parent._modules[a], parent._modules[b] = _ConvAct(conv, post), torch.nn.Identity()
    return twin


def torch_routes(net: torch.nn.Module, probe: torch.Tensor) -> dict[str, Callable]:
    """The eager, folded and blocked twins of ``net`` (one per name)."""
    folded = backbones.fuse_for_inference(net, probe, same_padding=False)
    padded = backbones.fuse_for_inference(net, probe)
    routes = {
        "eager": net,
        "BN folded": folded,
        "BN folded + blocked": backbones.block_for_inference(folded, probe),
        "BN folded + same-pad": padded,
        "BN folded + same-pad + blocked (the env's)": backbones.block_for_inference(padded, probe),
    }
    acts = onednn_activations(padded)
    if acts is not None:
        routes["BN folded + same-pad + oneDNN act (private op)"] = acts
        routes["BN folded + same-pad + oneDNN act + blocked"] = backbones.block_for_inference(acts, probe)
    return routes


def jit_route(net: torch.nn.Module, probe: torch.Tensor) -> Callable:
    traced = torch.jit.trace(net, probe, check_trace=False)
    return torch.jit.optimize_for_inference(torch.jit.freeze(traced.eval()))


def onnxruntime_route(net: torch.nn.Module, probe: torch.Tensor, folder: str) -> Callable:
    import onnxruntime as ort  # noqa: PLC0415 - optional, not a dependency

    path = os.path.join(folder, "lite0.onnx")
    torch.onnx.export(
        net, (probe,), path, dynamo=False, input_names=["x"], output_names=["f"], dynamic_axes={"x": {0: "b"}}
    )
    so = ort.SessionOptions()
    so.intra_op_num_threads = so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    session = ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])
    return lambda x: torch.from_numpy(session.run(None, {"x": x.contiguous().numpy()})[0])


def openvino_routes(net: torch.nn.Module, probe: torch.Tensor, batches: list[int]) -> dict[int, Callable]:
    import openvino as ov  # noqa: PLC0415 - optional, not a dependency

    core = ov.Core()
    out = {}
    for b in batches:  # one static-shape model per batch
        model = ov.convert_model(net, example_input=probe[:1].repeat(b, 1, 1, 1), input=[b, 3, IMAGE_SIZE, IMAGE_SIZE])
        compiled = core.compile_model(
            model,
            "CPU",
            {"INFERENCE_NUM_THREADS": 1, "NUM_STREAMS": 1, "INFERENCE_PRECISION_HINT": "f32"},
        )
        out[b] = lambda x, c=compiled: torch.from_numpy(c(x.contiguous().numpy())[0])
    return out


def compile_routes(net: torch.nn.Module, batches: list[int]) -> tuple[dict[int, Callable], dict]:
    """One inductor compile per batch size (static shapes, ``freezing``); -> (fns, {batch: seconds or error})."""
    import torch._inductor.config as inductor_config  # noqa: PLC0415 - only this route

    inductor_config.freezing = True
    fns, info = {}, {}
    for b in batches:
        fn = torch.compile(net, dynamic=False)
        t = time.perf_counter()
        try:
            fn(_images(b))
        except Exception as e:  # a compiler or toolchain failure on this machine: recorded, the route skipped
            info[b] = {"error": f"{type(e).__name__}: {' '.join(str(e).split())[:300]}"}
            logger.warning("torch.compile failed at batch %d: %s", b, info[b]["error"])
            logger.debug("%s", traceback.format_exc())
            continue
        info[b] = {"compile_s": time.perf_counter() - t}
        fns[b] = fn
        torch._dynamo.reset()  # the next batch compiles from scratch too (its time is its own)
    return fns, info


@torch.no_grad()
def main(
    batches: tuple[int, ...] = (1, 4, 16, 32, 64),
    rounds: int = 7,
    compile: bool = True,
    out: str | None = None,
    md: str | None = None,
    command: str = "python examples/bench_kernels.py",
) -> dict:
    if out:
        check_output_file(out, "--out", suffix=".json")
    if md:
        check_output_file(md, "--md", suffix=".md")
    set_threads(1)
    batches = sorted(set(batches))
    net = backbones.build_backbone("efficientnet_lite0", pretrained=True).eval()
    probe = _images(2)
    # fns[route][batch] -> callable(x) -> features
    fns: dict[str, dict[int, Callable]] = {k: dict.fromkeys(batches, f) for k, f in torch_routes(net, probe).items()}
    fns["jit freeze"] = dict.fromkeys(batches, jit_route(net, probe))
    skipped: dict[str, str] = {}
    compile_info: dict = {}
    if compile:
        c, compile_info = compile_routes(net, batches)
        if c:
            fns["torch.compile"] = c
    else:
        skipped["torch.compile"] = "--no-compile"
    folder = tempfile.mkdtemp(prefix="bench_kernels_")
    for name, build in (
        ("onnxruntime", lambda: dict.fromkeys(batches, onnxruntime_route(net, probe, folder))),
        ("openvino", lambda: openvino_routes(net, probe, batches)),
    ):
        try:
            fns[name] = build()
        except ImportError as e:
            skipped[name] = f"not installed ({e.name})"
        except Exception as e:  # an export or conversion failure: recorded
            skipped[name] = f"{type(e).__name__}: {' '.join(str(e).split())[:300]}"
    xs = {b: _images(b) for b in batches}
    refs = {b: net(xs[b]) for b in batches}
    errors = {r: {b: _rel(f(xs[b]), refs[b]) for b, f in per.items()} for r, per in fns.items()}
    for per in fns.values():  # warm-up: one call each
        for b, f in per.items():
            f(xs[b])
    calls = {b: max(1, 16 // b) for b in batches}  # >= 16 images per timing
    ms: dict[str, dict[int, list[float]]] = {r: {b: [] for b in per} for r, per in fns.items()}
    order = list(fns)
    for i in range(rounds):
        logger.info("round %d of %d", i + 1, rounds)
        for b in batches:
            for r in order[i % len(order) :] + order[: i % len(order)]:  # a rotated order each round
                if b not in fns[r]:
                    continue
                f, x = fns[r][b], xs[b]
                t = time.perf_counter()
                for _ in range(calls[b]):
                    f(x)
                ms[r][b].append(1000 * (time.perf_counter() - t) / calls[b] / b)
    table: dict[str, dict[str, dict]] = {}
    for b in batches:
        present = [r for r in fns if b in fns[r]]
        fastest_each_round = [min(ms[r][b][i] for r in present) for i in range(rounds)]
        for r in present:
            ratios = [t / f for t, f in zip(ms[r][b], fastest_each_round)]
            table.setdefault(r, {})[str(b)] = {
                "ms_per_image": _median(ms[r][b]),
                "ms_per_image_min_max": [min(ms[r][b]), max(ms[r][b])],
                "ratio_to_fastest": _median(ratios),
                "ratio_min_max": [min(ratios), max(ratios)],
                "relative_error_vs_eager": errors[r][b],
            }
    result = {
        "command": command,
        "backbone": "efficientnet_lite0 (ImageNet), 128 px, channels-last float32",
        "threads": 1,
        "rounds": rounds,
        "batches": batches,
        "calls_per_timing": calls,
        "torch": torch.__version__,
        "mkldnn": torch.backends.mkldnn.is_available(),
        "machine": {"cpu": _cpu_name(), "cores": os.cpu_count(), "python": platform.python_version()},
        "load_average_after": list(os.getloadavg()),
        "fuse_rtol": backbones.FUSE_RTOL,
        "routes": table,
        "torch_compile": compile_info,
        "skipped": skipped,
        "versions": _versions(),
    }
    result["markdown"] = markdown(result)
    if out:
        atomic_write_json(out, result)
    if md:
        atomic_write_text(md, result["markdown"] + "\n")
    return result


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def _versions() -> dict:
    out = {}
    for mod in ("onnxruntime", "openvino", "timm"):
        try:
            out[mod] = __import__(mod).__version__
        except ImportError:
            continue
    return out


def markdown(r: dict) -> str:
    batches = [str(b) for b in r["batches"]]
    lines = [
        f"EfficientNet-Lite0 features, 128 px, one thread, {r['machine']['cpu']} ({r['machine']['cores']} cores), "
        f"torch {r['torch']}; median of {r['rounds']} interleaved rounds: ms per image (ratio to the fastest "
        f"route of the same round, median [min-max]); written by `{r['command']}`",
        "",
        "| route | " + " | ".join(f"batch {b}" for b in batches) + " | max rel. error |",
        "|---|" + "---|" * len(batches) + "---|",
    ]
    for route, per in r["routes"].items():
        cells = []
        for b in batches:
            c = per.get(b)
            cells.append(
                "-"
                if c is None
                else f"{c['ms_per_image']:.2f} ({c['ratio_to_fastest']:.2f} [{c['ratio_min_max'][0]:.2f}-"
                f"{c['ratio_min_max'][1]:.2f}])"
            )
        err = max(c["relative_error_vs_eager"] for c in per.values())
        lines.append(f"| {route} | " + " | ".join(cells) + f" | {err:.1e} |")
    if r["torch_compile"]:
        parts = [
            f"batch {b}: " + (f"{v['compile_s']:.0f} s" if "compile_s" in v else v["error"])
            for b, v in r["torch_compile"].items()
        ]
        lines += ["", "torch.compile, compile time: " + "; ".join(parts)]
    for name, why in r["skipped"].items():
        lines += ["", f"{name}: skipped ({why})"]
    return "\n".join(lines)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 4, 16, 32, 64], help="batch sizes")
    ap.add_argument("--rounds", type=int, default=7, help="interleaved rounds (median and spread reported)")
    ap.add_argument("--no-compile", dest="compile", action="store_false", help="skip torch.compile (minutes)")
    ap.add_argument("--out", help="also write the JSON here")
    ap.add_argument("--md", help="also write the Markdown table here")
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args()
    if args.rounds < 1:
        ap.error("--rounds must be >= 1")
    if any(b < 1 for b in args.batches):
        ap.error("--batches must be >= 1")
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s"
    )
    try:
        command = " ".join(["python", "examples/bench_kernels.py", *sys.argv[1:]])
        res = main(tuple(args.batches), args.rounds, args.compile, args.out, args.md, command)
    except ValueError as e:  # a bad --out / --md
        ap.exit(2, f"bench_kernels.py: error: {e}\n")
    print(json.dumps({k: v for k, v in res.items() if k not in ("markdown", "routes")}, indent=1))
    print(res["markdown"])
