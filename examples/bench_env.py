"""Environment throughput benchmark: env-steps/s of CVAEReloc-v0 as RL users run it (prints JSON + Markdown).

    python examples/bench_env.py [--sizes 64 128] [--seconds 6] [--threads 1] [--repeats 3] [--targets-only]
                                 [--out bench_env.json]

In one run, on this machine, at N = M = 32 and each image size: env-steps/s of the single env, a
``SyncVectorEnv`` of K = 8 single envs, an ``AsyncVectorEnv`` of 2 worker processes (one intra-op
thread each) and the batched vector env (``vector_entry_point``) at K = 8 and 32, with the main
process's intra-op threads, with ``inference_threads`` = one per core (chunks of the batch in
parallel threads, one intra-op thread each) and with ``inference_processes`` = one per core (the
chunks but one in worker processes with their own renderer, one intra-op thread each), with random
actions; at the largest size also the single and the batched env with the backbone as trained (``fuse_backbone=False``) and, unless
``--no-pyrender``, with pyrender's PBR renderer; the share of a step spent in render / backbone /
scoring / the rest (measured inside the steps, :attr:`envs.core.RelocCore.timings`); the CPU time
per env-step of all the processes that step (this one, the async workers and the inference workers:
user + system time, every thread included) and the cores that kept busy (CPU time / wall time), which
split each ratio of env-steps/s into less CPU time per env-step times more cores kept busy; and the
achieved GFLOP/s of the backbone and of the CVAE scoring (FLOPs counted by
``torch.utils.flop_counter``) against this machine's fp32 matmul peak measured in the same run (best
of 2048^3 and 1024^3 GEMMs on the same threads), and the backbone's ms per image at batch 32 and 1 as
trained and after each step of the env's inference twin (BatchNorm folded, "same" padding without a
padded copy, high-resolution layers in blocks of images). Every configuration runs ``--repeats`` times in
interleaved rounds; a row reports the median round (of an even count, the lower middle one) and the
range. The ratios of the last table compare rows of this run only.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time

import gymnasium as gym
import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

import envs  # noqa: F401  (registers CVAEReloc-v0)
from envs.core import PHASES
from reloc.backbones import block_for_inference, fuse_for_inference
from reloc.io import atomic_write_json, check_output_file
from reloc.runtime import set_threads

logger = logging.getLogger("bench_env")

N = M = 32


def matmul_peak_gflops(threads: int, repeats: int = 5) -> float:
    """Best fp32 GEMM rate (GFLOP/s) of 1024^3 and 2048^3 products on ``threads`` threads."""
    best = 0.0
    for n in (1024, 2048):
        a, b = torch.randn(n, n), torch.randn(n, n)
        a @ b
        for _ in range(repeats):
            t = time.perf_counter()
            a @ b
            best = max(best, 2 * n**3 / (time.perf_counter() - t) / 1e9)
    return best


def _cpu_seconds(pids: tuple[int, ...] = ()) -> float | None:
    """CPU seconds (user + system) used so far by this process (all its threads, llvmpipe's included) and
    by the processes ``pids`` (from ``/proc``; None where it cannot be read)."""
    total = time.process_time()
    for pid in pids:
        try:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()  # after "pid (comm)": fields 3, 4, ...
        except OSError:
            return None
        total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime
    return total


def _run(step, reset, k: int, seconds: float, min_steps: int, pids: tuple[int, ...] = ()) -> tuple[float, int, dict]:
    """Step for ~``seconds`` (at least ``min_steps`` calls) after 2 warm-up calls.

    -> (env-steps/s, calls, CPU use): the CPU milliseconds per env-step of this process and the worker
    processes ``pids`` together, and how many cores that kept busy on average (CPU time / wall time).
    """
    reset()
    step()
    step()
    calls, t0, cpu0 = 0, time.perf_counter(), _cpu_seconds(pids)
    while calls < min_steps or time.perf_counter() - t0 < seconds:
        step()
        calls += 1
    wall, cpu1 = time.perf_counter() - t0, _cpu_seconds(pids)
    cpu = {}
    if cpu0 is not None and cpu1 is not None:
        cpu = {"cpu_ms_per_env_step": 1000 * (cpu1 - cpu0) / (calls * k), "cores_busy": (cpu1 - cpu0) / wall}
    return calls * k / wall, calls, cpu


def _env_kwargs(size: int, backend: str, fuse: bool, device: str) -> dict:
    """The env keyword arguments of the single and the batched rows."""
    return {
        "image_size": size,
        "n_samples": N,
        "m_samples": M,
        "render_backend": backend,
        "fuse_backbone": fuse,
        "device": device,
    }


def bench_single(size: int, seconds: float, backend: str = "lean", fuse: bool = True, device: str = "cpu") -> dict:
    env = gym.make("CVAEReloc-v0", **_env_kwargs(size, backend, fuse, device))
    rng = np.random.default_rng(0)
    core = env.unwrapped.core

    def step():
        _, _, term, trunc, _ = env.step(int(rng.integers(8)))
        if term or trunc:
            env.reset()

    env.reset(seed=0)
    env.step(0)
    core.timings = {}
    t0 = time.perf_counter()
    rate, calls, cpu = _run(step, lambda: None, 1, seconds, 10)
    wall = time.perf_counter() - t0
    out = {"mode": "single", "K": 1, "env_steps_per_s": rate, "backend": backend, "fused": fuse, **cpu}
    out.update(_shares(core.timings, wall))
    env.close()
    return out


def bench_sync(size: int, k: int, seconds: float) -> dict:
    vec = gym.make_vec("CVAEReloc-v0", num_envs=k, vectorization_mode="sync", image_size=size, n_samples=N, m_samples=M)
    vec.reset(seed=0)
    rate, _, cpu = _run(lambda: vec.step(vec.action_space.sample()), lambda: None, k, seconds, 3)
    vec.close()
    return {"mode": "sync", "K": k, "env_steps_per_s": rate, **cpu}


def bench_async(size: int, workers: int, seconds: float) -> dict:
    vec = gym.make_vec(
        "CVAEReloc-v0",
        num_envs=workers,
        vectorization_mode="async",
        vector_kwargs={"context": "spawn"},  # this process holds a GL context and torch's thread pool
        image_size=size,
        n_samples=N,
        m_samples=M,
    )
    vec.reset(seed=0)
    pids = tuple(p.pid for p in vec.processes)
    rate, _, cpu = _run(lambda: vec.step(vec.action_space.sample()), lambda: None, workers, seconds, 10, pids)
    threads = vec.get_attr("torch_threads")
    vec.close()
    return {"mode": "async", "K": workers, "env_steps_per_s": rate, "worker_threads": list(threads), **cpu}


def bench_batched(
    size: int,
    k: int,
    seconds: float,
    backend: str = "lean",
    fuse: bool = True,
    inference_threads: int | None = None,
    device: str = "cpu",
    inference_processes: int | None = None,
) -> dict:
    threads = torch.get_num_threads()
    vec = gym.make_vec(
        "CVAEReloc-v0",
        num_envs=k,
        vectorization_mode="vector_entry_point",
        inference_threads=inference_threads,
        inference_processes=inference_processes,
        **_env_kwargs(size, backend, fuse, device),
    )
    core = vec.unwrapped.core
    vec.reset(seed=0)  # starts the inference_processes workers
    vec.step(vec.action_space.sample())
    core.timings = {}
    t0 = time.perf_counter()
    step = lambda: vec.step(vec.action_space.sample())  # noqa: E731
    rate, calls, cpu = _run(step, lambda: None, k, seconds, 3, core.worker_pids)
    wall = time.perf_counter() - t0
    out = {"mode": "batched", "K": k, "env_steps_per_s": rate, "backend": backend, "fused": fuse, **cpu}
    out["inference_threads"] = inference_threads or 1
    out["inference_processes"] = inference_processes or 1
    out.update(_shares(core.timings, wall))
    out["ms_per_env_step"] = {p: 1000 * core.timings.get(p, 0.0) / (calls + 2) / k for p in PHASES}
    vec.close()
    set_threads(threads)  # inference_threads > 1 set the process to one intra-op thread
    return out


def _shares(timings: dict, wall: float) -> dict:
    shares = {p: timings.get(p, 0.0) / wall for p in PHASES}
    shares["rest"] = max(0.0, 1.0 - sum(shares.values()))
    return {"share": shares}


@torch.no_grad()
def compute_efficiency(k: int, peak: float, repeats: int = 5) -> dict:
    """GFLOP/s of the backbone and the scoring at batch ``k`` (bundled model, random inputs), against the
    larger of ``peak`` (measured before) and the matmul peak measured again right before (a shared host's
    speed drifts over a run: the fractions are then conservative; :func:`main` divides every round by the
    run's largest peak)."""
    peak_before, peak_now = peak, matmul_peak_gflops(torch.get_num_threads())
    peak = max(peak_before, peak_now)
    env = gym.make("CVAEReloc-v0", n_samples=N, m_samples=M)
    plain = gym.make("CVAEReloc-v0", n_samples=N, m_samples=M, fuse_backbone=False)
    model = env.unwrapped.model
    S = model.config.image_size
    x = torch.rand(k, 3, S, S).contiguous(memory_format=torch.channels_last)
    feats = torch.randn(k, model.feature_dim)
    gens = [torch.Generator().manual_seed(i) for i in range(k)]
    with FlopCounterMode(display=False) as fc:  # the backbone as trained: the counter does not see oneDNN's fused ops
        plain.unwrapped.model.backbone(x)
    backbone_flops = fc.get_total_flops()
    plain.close()
    with FlopCounterMode(display=False) as fc:
        model.epistemic_score(features=feats, n=N, m=M, generator=gens)
    scoring_flops = fc.get_total_flops()

    def best(fn) -> float:
        fn()
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t)
        return min(times)

    t_backbone = best(lambda: model.backbone(x))
    t_scoring = best(lambda: model.epistemic_score(features=feats, n=N, m=M, generator=gens))
    with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
        model.epistemic_score(features=feats, n=N, m=M, generator=gens)
    gemm = {"aten::addmm", "aten::mm", "aten::bmm", "aten::addmm_", "aten::baddbmm", "aten::matmul"}
    total = sum(e.self_cpu_time_total for e in prof.key_averages())
    by_op = sorted(((e.key, e.self_cpu_time_total / total) for e in prof.key_averages()), key=lambda kv: -kv[1])
    env.close()
    gf_b, gf_s = backbone_flops / t_backbone / 1e9, scoring_flops / t_scoring / 1e9
    return {
        "batch": k,
        "matmul_peak_gflops": peak,
        "matmul_peak_gflops_before_and_here": [peak_before, peak_now],
        "backbone_gflop_per_image": backbone_flops / k / 1e9,
        "backbone_gflops": gf_b,
        "backbone_fraction_of_peak": gf_b / peak,
        "scoring_gflop_per_image": scoring_flops / k / 1e9,
        "scoring_gflops": gf_s,
        "scoring_fraction_of_peak": gf_s / peak,
        "scoring_time_share_gemm": sum(v for k_, v in by_op if k_ in gemm),
        "scoring_top_ops": [(k_, round(v, 3)) for k_, v in by_op[:8]],
    }


@torch.no_grad()
def backbone_variants(k: int, repeats: int = 5) -> dict:
    """ms per image of the bundled backbone at batch ``k`` and 1, as trained and after each step of
    :meth:`reloc.posemodel.PoseModel.fuse_backbone` (BatchNorm folded; TensorFlow-"same" padding without
    a padded copy; the high-resolution layers in blocks of images), timed in interleaved rounds (median)."""
    env = gym.make("CVAEReloc-v0", n_samples=N, m_samples=M, fuse_backbone=False)
    net = env.unwrapped.model.backbone.eval()
    S = env.unwrapped.model.config.image_size
    probe = torch.rand(2, 3, S, S, generator=torch.Generator().manual_seed(0)).contiguous(
        memory_format=torch.channels_last
    )
    folded_only = fuse_for_inference(net, probe, same_padding=False)
    folded = fuse_for_inference(net, probe)
    variants = {
        "as trained": net,
        "BatchNorm folded": folded_only,
        "+ same padding without a padded copy": folded,
        "+ blocked (the env's default)": block_for_inference(folded, probe),
    }
    out = {}
    for b in (k, 1):
        x = torch.rand(b, 3, S, S).contiguous(memory_format=torch.channels_last)
        calls = max(1, 8 // b)  # batch 1: several calls per timing
        times: dict[str, list[float]] = {name: [] for name in variants}
        for fn in variants.values():
            fn(x)
        for _ in range(repeats):
            for name, fn in variants.items():
                t = time.perf_counter()
                for _ in range(calls):
                    fn(x)
                times[name].append(1000 * (time.perf_counter() - t) / calls / b)
        out[f"batch {b}"] = {name: sorted(v)[len(v) // 2] for name, v in times.items()}
    env.close()
    return out


def _default_rows(rows: list[dict], size: int) -> list[dict]:
    """The rows of ``size`` in each mode's default configuration: the lean renderer, the fused backbone."""
    return [r for r in rows if r["size"] == size and r.get("backend") in (None, "lean") and r.get("fused", True)]


def _range(r: dict) -> str:
    return f" ({r['min']:.1f}-{r['max']:.1f})" if len(r.get("rounds", ())) > 1 else ""


def _chunking(r: dict) -> str:
    """How a batched row splits its batch: one batch, or chunks in threads or processes."""
    if r.get("mode") != "batched":
        return ""
    if r.get("inference_processes", 1) > 1:
        return f"{r['inference_processes']} processes"
    if r.get("inference_threads", 1) > 1:
        return f"{r['inference_threads']} threads"
    return "one batch"


def markdown(rows: list[dict], eff: dict, threads: int, paired: dict | None = None) -> str:
    lines = [
        f"CVAEReloc-v0, N = M = {N}, {threads} intra-op thread(s) in the main process, {os.cpu_count()} cores; "
        "env-steps/s: the median round of the interleaved rounds (of an even count, the lower middle one; range)",
        "",
        "| size | mode | K | chunks | backbone | renderer | env-steps/s | CPU ms / env-step | cores busy "
        "| render | backbone | scoring | rest |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        sh = r.get("share")
        parts = " | ".join(f"{100 * sh[p]:.0f} %" for p in (*PHASES, "rest")) if sh else " | | | "
        backend, fused = r.get("backend", "lean"), "fused" if r.get("fused", True) else "as trained"
        cpu = f"{r['cpu_ms_per_env_step']:.1f} | {r['cores_busy']:.2f}" if "cores_busy" in r else " | "
        lines.append(
            f"| {r['size']} | {r['mode']} | {r['K']} | {_chunking(r)} | {fused} | {backend} | "
            f"{r['env_steps_per_s']:.1f}{_range(r)} | {cpu} | {parts} |"
        )
    for size in sorted({r["size"] for r in rows}):
        default = _default_rows(rows, size)
        single = next(r["env_steps_per_s"] for r in default if r["mode"] == "single")
        async_row = next(r for r in default if r["mode"] == "async")
        async2 = async_row["env_steps_per_s"]
        for r in default:
            if r["mode"] == "batched" and r["K"] == 32:
                b32 = r["env_steps_per_s"]
                split = ""
                if "cores_busy" in r and "cores_busy" in async_row:  # rate = cores busy / CPU time per env-step
                    split = (
                        f" = {async_row['cpu_ms_per_env_step'] / r['cpu_ms_per_env_step']:.2f}x less CPU time per "
                        f"env-step x {r['cores_busy'] / async_row['cores_busy']:.2f}x the cores kept busy"
                    )
                lines.append(
                    f"\n{size}², batched K=32, {_chunking(r)}: / single = "
                    f"{b32 / single:.2f}x (target >= 3), / async 2 workers = {b32 / async2:.2f}x (target >= 2){split}, "
                    f"{b32:.1f} env-steps/s (target >= 100 at 128²)"
                )
    for size, entry in (paired or {}).items():
        parts = []
        for name in ("single", "async"):
            e = entry[name]
            parts.append(
                f"/ {name} = {e['median']:.2f}x (rounds {min(e['rounds']):.2f}-{max(e['rounds']):.2f}; "
                f"{e['rounds_meeting_target']} of {len(e['rounds'])} rounds >= {e['target']:g})"
            )
        head = f"\n{size}², batched K=32, {entry['chunks']}, paired round by round (median): "
        lines.append(head + ", ".join(parts))
    fractions = eff.get("scoring_fraction_of_peak_rounds", [])
    rounds = (
        f"; rounds {100 * min(fractions):.0f}-{100 * max(fractions):.0f} %, {sum(f >= 0.5 for f in fractions)} of "
        f"{len(fractions)} >= 50 %"
        if len(fractions) > 1
        else ""
    )
    lines.append(
        f"\nCompute at batch {eff['batch']}: fp32 matmul peak {eff['matmul_peak_gflops']:.0f} GFLOP/s; backbone "
        f"{eff['backbone_gflops']:.0f} GFLOP/s ({100 * eff['backbone_fraction_of_peak']:.0f} %, "
        f"{eff['backbone_gflop_per_image']:.2f} GFLOP/image); scoring {eff['scoring_gflops']:.0f} GFLOP/s "
        f"({100 * eff['scoring_fraction_of_peak']:.0f} %, target >= 50 %{rounds}; {eff['scoring_gflop_per_image']:.2f} "
        f"GFLOP/image; GEMMs take {100 * eff['scoring_time_share_gemm']:.0f} % of its time)"
    )
    variants = eff.get("backbone_ms_per_image")
    if variants:
        batches = list(variants)
        lines += ["", f"| backbone, ms per image | {' | '.join(batches)} |", "|---|" + "---|" * len(batches)]
        for name in variants[batches[0]]:
            lines.append(f"| {name} | " + " | ".join(f"{variants[b][name]:.2f}" for b in batches) + " |")
    return "\n".join(lines)


def configurations(sizes, compare_pyrender: bool, targets_only: bool = False) -> list[tuple]:
    """(size, bench function, args, keyword arguments) of every row, in the order of a round; with
    ``targets_only`` just the rows of the targets (single, async, batched K = 32 in processes)."""
    W = os.cpu_count() or 1  # one inference thread per core
    rows = []
    for size in sizes:
        single, async2 = (size, bench_single, (), {}), (size, bench_async, (2,), {})
        target = (size, bench_batched, (32,), {"inference_processes": W})
        if targets_only:
            rows += [single, async2, target]
            continue
        rows += [
            single,
            (size, bench_sync, (8,), {}),
            async2,
            (size, bench_batched, (8,), {}),
            (size, bench_batched, (32,), {}),
            (size, bench_batched, (8,), {"inference_threads": W}),
            (size, bench_batched, (32,), {"inference_threads": W}),
            (size, bench_batched, (8,), {"inference_processes": W}),
            target,
        ]
    if targets_only:
        return rows
    big = max(sizes)  # the backbone as trained (unfused), and pyrender's PBR path
    rows += [
        (big, bench_single, (), {"fuse": False}),
        (big, bench_batched, (32,), {"fuse": False}),
        (big, bench_batched, (32,), {"fuse": False, "inference_threads": W}),
    ]
    if compare_pyrender:
        rows += [(big, bench_single, (), {"backend": "pyrender"}), (big, bench_batched, (32,), {"backend": "pyrender"})]
    return rows


def paired_ratios(rows: list[dict]) -> dict:
    """Per size: batched K = 32 (the row with the most inference processes) over the single and over the
    async env, round by round (a round's rows run minutes apart at most, about one with ``--targets-only``,
    so a slow spell of a shared host touches both sides of a ratio): each round's ratio, their median and
    how many rounds met the target."""
    out = {}
    for size in sorted({r["size"] for r in rows}):
        default = _default_rows(rows, size)
        single = next((r for r in default if r["mode"] == "single"), None)
        async_row = next((r for r in default if r["mode"] == "async"), None)
        batched = [r for r in default if r["mode"] == "batched" and r["K"] == 32]
        if single is None or async_row is None or not batched:
            continue
        b32 = max(batched, key=lambda r: r.get("inference_processes", 1))
        entry = {"chunks": _chunking(b32)}
        for name, base, target in (("single", single, 3.0), ("async", async_row, 2.0)):
            ratios = [b / a for b, a in zip(b32["rounds"], base["rounds"])]
            entry[name] = {
                "rounds": ratios,
                "median": float(np.median(ratios)),
                "target": target,
                "rounds_meeting_target": sum(x >= target for x in ratios),
            }
        out[str(size)] = entry
    return out


def main(
    sizes=(64, 128),
    seconds: float = 6.0,
    threads: int | None = 1,
    out: str | None = None,
    compare_pyrender: bool = True,
    repeats: int = 3,
    targets_only: bool = False,
) -> dict:
    """``repeats`` rounds over all configurations and the compute efficiency, interleaved (a slow spell of
    a shared host then touches every row alike); a row reports the median round's env-steps/s and shares,
    and the range; the compute efficiency its median round (by the scoring's fraction of the run's largest
    matmul peak) and the figures of every round. ``targets_only``: just the rows of the targets, and no
    backbone variants."""
    if out:
        check_output_file(out, "--out", suffix=".json")
    threads = set_threads(threads)
    peak = matmul_peak_gflops(threads)
    confs = configurations(sizes, compare_pyrender, targets_only)
    runs: list[list[dict]] = [[] for _ in confs]
    effs: list[dict] = []
    for r in range(repeats):
        for j, (size, fn, args, kw) in enumerate(confs):
            row = {"size": size, **fn(size, *args, seconds, **kw)}
            logger.info("round %d/%d: %s", r + 1, repeats, row)
            runs[j].append(row)
        effs.append(compute_efficiency(32, peak))
        peak = effs[-1]["matmul_peak_gflops"]  # the largest so far
        logger.info("round %d/%d: scoring at %.0f GFLOP/s", r + 1, repeats, effs[-1]["scoring_gflops"])
    for e in effs:  # every round against the run's largest peak
        e["matmul_peak_gflops"] = peak
        for part in ("backbone", "scoring"):
            e[f"{part}_fraction_of_peak"] = e[f"{part}_gflops"] / peak
    rows = []
    for rr in runs:
        rates = sorted(x["env_steps_per_s"] for x in rr)
        median = sorted(rr, key=lambda x: x["env_steps_per_s"])[(len(rr) - 1) // 2]
        rows.append({**median, "rounds": [x["env_steps_per_s"] for x in rr], "min": rates[0], "max": rates[-1]})
    eff = dict(sorted(effs, key=lambda e: e["scoring_fraction_of_peak"])[(len(effs) - 1) // 2])
    for key in ("scoring_fraction_of_peak", "backbone_fraction_of_peak", "scoring_gflops", "backbone_gflops"):
        eff[f"{key}_rounds"] = [e[key] for e in effs]
    eff["matmul_peak_gflops_rounds"] = [e["matmul_peak_gflops_before_and_here"][1] for e in effs]
    if not targets_only:
        eff["backbone_ms_per_image"] = backbone_variants(32)
    result = {"threads": threads, "n_samples": N, "m_samples": M, "repeats": repeats, "targets_only": targets_only}
    result.update({"rows": rows, "compute": eff, "paired_ratios": paired_ratios(rows)})
    result["markdown"] = markdown(rows, eff, threads, result["paired_ratios"])
    if out:
        atomic_write_json(out, result)
    return result


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[64, 128])
    ap.add_argument("--seconds", type=float, default=6.0, help="stepping time per configuration")
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads of the main process")
    ap.add_argument("--out", help="also write the JSON here")
    ap.add_argument("--no-pyrender", action="store_true", help="skip the rows with pyrender's PBR renderer")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved rounds over all rows (median reported)")
    ap.add_argument(
        "--targets-only",
        action="store_true",
        help="only the rows of the targets: single, async, batched K=32 (processes)",
    )
    a = ap.parse_args()
    if a.repeats < 1 or a.seconds <= 0:
        ap.error("--repeats must be >= 1 and --seconds > 0")
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        res = main(
            tuple(a.sizes),
            a.seconds,
            a.threads,
            a.out,
            compare_pyrender=not a.no_pyrender,
            repeats=a.repeats,
            targets_only=a.targets_only,
        )
    except ValueError as e:  # a bad --out
        ap.exit(2, f"bench_env.py: error: {e}\n")
    print(json.dumps({k: v for k, v in res.items() if k != "markdown"}, indent=1))
    print(res["markdown"])
