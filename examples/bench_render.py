"""Rendering benchmark for synth_scenes (not a test): prints one JSON document.

    PYOPENGL_PLATFORM=egl python examples/bench_render.py [--frames 200] [--miniworld-path DIR]

All figures come from this one run on this machine; on a shared machine compare ratios, not
absolute rates. Each rate is the best of ``--reps`` repetitions, interleaved with the rates it
is compared with (frames/s of ``Renderer.render``, lit, RGB only, after a warm-up);
``cpu_fps`` divides by the process CPU time instead (all llvmpipe threads included).

* ``render_fps[backend][family][size]`` at 64, 128 and 224 px, backends ``lean`` and ``pyrender``.
* ``batch_128``: ``Renderer.render_many`` with K = 8 and 32 views per call against single views.
* ``pixels_lean_vs_pyrender``: mean absolute difference (grey levels) and share of pixels that
  differ (any channel) between the two backends, 128 px, per family.
* ``frame_split_ms``: where a 128 px corridor frame goes, per backend: ``draw`` (Python, GL calls,
  llvmpipe's vertex stage and binning), ``raster`` (fragment work, waited for with ``glFinish``),
  ``resolve`` (pyrender's MSAA blit), ``readback`` (``glReadPixels`` / ``glGetTexImage``) and
  ``numpy`` (flip, crop, depth conversion); pyrender also with its ``FLAT`` shader
  (``shader_ms``: what the PBR shader costs) and both with ``depth=True``.
* ``llvmpipe_threads``: the corridor at 128 px in a fresh process per ``LP_NUM_THREADS``
  setting (default = llvmpipe's choice, one thread per CPU; 1; 0 = rasterise in the caller),
  the settings alternating twice, best kept.
* ``miniworld``: MiniWorld-Hallway-v0 and MiniWorld-FourRooms-v0 steps/s (random actions,
  headless pyglet on EGL, obs_width = obs_height) at 64 and 128 px, interleaved with the
  corridor (lean, single view and K = 32) in the same run, and the ratios. MiniWorld runs in a
  worker process (its own GL context; it needs ``pyglet<2``): install it with
  ``pip install miniworld`` where that is allowed, or ``pip install --target DIR --no-deps
  miniworld==2.1.0 pyglet==1.5.31`` and pass ``--miniworld-path DIR``. Skipped, with the
  reason, when it cannot be imported.
* ``generate`` (with ``--gen-frames N``): dataset generation with 1 and 2 worker processes.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from synth_scenes import FAMILIES, GenerateConfig, Renderer, generate_dataset, get_renderer, make_scene
from synth_scenes import gl as G
from synth_scenes.pbr import pyrender_backend
from synth_scenes.raster import lean_rasterizer

logger = logging.getLogger("bench_render")

SIZES = (64, 128, 224)
MINIWORLD_ENVS = ("MiniWorld-Hallway-v0", "MiniWorld-FourRooms-v0")


# ---------------------------------------------------------------------------------------- helpers
def _timed(fn) -> tuple[float, float]:
    """(wall seconds, process CPU seconds) of ``fn()``."""
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


def _render_all(renderer: Renderer, scene, poses, k: int = 1) -> None:
    if k == 1:
        for T in poses:
            renderer.render(scene, T)
    else:
        for i in range(0, len(poses), k):
            renderer.render_many(scene, poses[i : i + k])


def _interleaved_fps(cases: dict, reps: int) -> dict:
    """Best-of-``reps`` (wall fps, cpu fps) per case; ``cases``: name -> (renderer, scene, poses, k).

    Every repetition runs each case once, in turn, so that a change of machine load hits all
    cases alike; one warm-up call per case first."""
    for renderer, scene, poses, k in cases.values():
        _render_all(renderer, scene, poses[: max(k, 5)], k)
    best = {name: (0.0, 0.0) for name in cases}
    for _ in range(reps):
        for name, (renderer, scene, poses, k) in cases.items():
            wall, cpu = _timed(lambda r=renderer, s=scene, p=poses, k=k: _render_all(r, s, p, k))
            n = len(poses)
            best[name] = (max(best[name][0], n / wall), max(best[name][1], n / max(cpu, 1e-9)))
    return {name: (round(w, 1), round(c, 1)) for name, (w, c) in best.items()}


# ---------------------------------------------------------------------------------------- sections
def render_rates(frames: int, pyrender_frames: int, reps: int) -> dict:
    """fps and cpu fps per backend, family and size; both backends interleaved per (family, size)."""
    out = {"fps": {"lean": {}, "pyrender": {}}, "cpu_fps": {"lean": {}, "pyrender": {}}}
    for family in FAMILIES:
        scene = make_scene(family)
        poses = scene.test_poses(frames, np.random.default_rng(0))
        for backend in ("lean", "pyrender"):
            out["fps"][backend][family], out["cpu_fps"][backend][family] = {}, {}
        for size in SIZES:
            cases = {
                backend: (get_renderer(size, size, backend=backend), scene, poses[:n], 1)
                for backend, n in (("lean", frames), ("pyrender", pyrender_frames))
            }
            for backend, (wall, cpu) in _interleaved_fps(cases, reps).items():
                out["fps"][backend][family][str(size)] = wall
                out["cpu_fps"][backend][family][str(size)] = cpu
    return out


def batch_rates(frames: int, reps: int, size: int = 128) -> dict:
    """Lean fps at ``size`` px: single views against render_many with K = 8 and 32 (interleaved)."""
    out = {}
    r = get_renderer(size, size)
    for family in FAMILIES:
        scene = make_scene(family)
        poses = scene.test_poses(frames, np.random.default_rng(0))
        rates = _interleaved_fps({f"k{k}_fps": (r, scene, poses, k) for k in (1, 8, 32)}, reps)
        row = {name: wall for name, (wall, _) in rates.items()}
        row["k8_speedup"] = round(row["k8_fps"] / row["k1_fps"], 2)
        row["k32_speedup"] = round(row["k32_fps"] / row["k1_fps"], 2)
        out[family] = row
    return out


def pixel_difference(n: int = 64, size: int = 128) -> dict:
    """Lean vs pyrender pixels: mean |difference| (grey levels), share of pixels that differ."""
    out = {}
    for family in FAMILIES:
        scene = make_scene(family)
        poses = scene.test_poses(n, np.random.default_rng(1))
        a = get_renderer(size, size).render_many(scene, poses).astype(np.int16)
        b = get_renderer(size, size, backend="pyrender").render_many(scene, poses).astype(np.int16)
        d = np.abs(a - b)
        out[family] = {
            "mean_abs": round(float(d.mean()), 2),
            "share_differing": round(float((d.max(axis=-1) > 0).mean()), 3),
            "share_differing_gt8": round(float((d.max(axis=-1) > 8).mean()), 3),
            "mean_lean": round(float(a.mean()), 1),
            "mean_pyrender": round(float(b.mean()), 1),
        }
    return out


def _lean_split(scene, poses, depth: bool, k: int = 1) -> dict:
    lean = lean_rasterizer()
    r = get_renderer(128, 128)
    r.render_many(scene, poses[:k], depth=depth)
    lean.timings = dict.fromkeys(lean.timings, 0.0)
    lean.profile = True
    try:
        wall, _ = _timed(lambda: [r.render_many(scene, poses[i : i + k], depth=depth) for i in range(0, len(poses), k)])
    finally:
        lean.profile = False
    per = 1000.0 / len(poses)
    split = {key: round(v * per, 3) for key, v in lean.timings.items()}
    split["total"] = round(wall * per, 3)
    split["other_python"] = round(split["total"] - sum(lean.timings.values()) * per, 3)
    return split


def _pyrender_split(scene, poses, depth: bool, flat: bool = False) -> dict:
    """pyrender 0.1.45's frame, with its readback re-implemented step by step to time each step."""
    pyrender = G.import_pyrender()
    from OpenGL import GL  # noqa: PLC0415 - after the GL platform is chosen (synth_scenes.gl)

    off = G.shared_offscreen_renderer(128, 128)
    gl_scene = pyrender_backend().gl_scene(scene)
    gl_scene.scene.set_pose(gl_scene.camera_node, poses[0])
    gl_scene.set_light_scale(1.0)
    flags = pyrender.RenderFlags.FLAT if flat else pyrender.RenderFlags.NONE
    off.render(gl_scene.scene, flags)  # warm-up (uploads, shader compilation)
    inner = off._renderer
    t = dict.fromkeys(("raster", "resolve", "readback", "numpy"), 0.0)

    def timed_read(ps, fl):  # mirrors pyrender.Renderer._read_main_framebuffer (0.1.45)
        t0 = time.perf_counter()
        GL.glFinish()
        t1 = time.perf_counter()
        w, h = inner._main_fb_dims
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, inner._main_fb_ms)
        GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, inner._main_fb)
        GL.glBlitFramebuffer(0, 0, w, h, 0, 0, w, h, GL.GL_COLOR_BUFFER_BIT, GL.GL_LINEAR)
        GL.glBlitFramebuffer(0, 0, w, h, 0, 0, w, h, GL.GL_DEPTH_BUFFER_BIT, GL.GL_NEAREST)
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, inner._main_fb)
        GL.glFinish()
        t2 = time.perf_counter()
        depth_buf = GL.glReadPixels(0, 0, w, h, GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT)
        color_buf = GL.glReadPixels(0, 0, w, h, GL.GL_RGB, GL.GL_UNSIGNED_BYTE)
        t3 = time.perf_counter()
        d = np.flip(np.frombuffer(depth_buf, dtype=np.float32).reshape((h, w)), axis=0)
        inf = d == 1.0
        d = 2.0 * d - 1.0
        zn, zf = ps.main_camera_node.camera.znear, ps.main_camera_node.camera.zfar
        d[~inf] = 2.0 * zn * zf / (zf + zn - d[~inf] * (zf - zn))
        d[inf] = 0.0
        color = np.flip(np.frombuffer(color_buf, dtype=np.uint8).reshape((h, w, 3)), axis=0)
        t4 = time.perf_counter()
        for key, dt in zip(t, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
            t[key] += dt
        return color, d

    inner._read_main_framebuffer = timed_read
    try:
        t0 = time.perf_counter()
        for T in poses:
            gl_scene.scene.set_pose(gl_scene.camera_node, T)
            color, z = off.render(gl_scene.scene, flags)
            _rgb = np.ascontiguousarray(color[..., :3])  # what the backend keeps
            if depth:
                _z = np.asarray(z, dtype=np.float32)
        wall = time.perf_counter() - t0
    finally:
        del inner._read_main_framebuffer
    per = 1000.0 / len(poses)
    split = {key: round(v * per, 3) for key, v in t.items()}
    split["total"] = round(wall * per, 3)
    split["draw"] = round(split["total"] - sum(t.values()) * per, 3)  # set_pose, uniforms, GL calls, vertex stage
    return split


def frame_split(n: int) -> dict:
    """Time split of a 128 px corridor frame per backend (ms per frame)."""
    scene = make_scene("corridor")
    poses = scene.test_poses(n, np.random.default_rng(2))
    out = {
        "lean": _lean_split(scene, poses, depth=False),
        "lean_depth": _lean_split(scene, poses, depth=True),
        "lean_batch32": _lean_split(scene, poses, depth=False, k=32),
        "pyrender": _pyrender_split(scene, poses, depth=False),
        "pyrender_flat_shader": _pyrender_split(scene, poses, depth=False, flat=True),
    }
    out["pyrender_shader_ms"] = round(out["pyrender"]["raster"] - out["pyrender_flat_shader"]["raster"], 3)
    out["note"] = "pyrender always reads depth back and resolves 4x MSAA; the lean renderer reads depth only if asked"
    return out


def _thread_worker(frames: int) -> None:
    """In a fresh process: corridor 128 px fps (lean single / K = 32, pyrender single) under this LP_NUM_THREADS."""
    scene = make_scene("corridor")
    poses = scene.test_poses(frames, np.random.default_rng(0))
    lean, pyr = get_renderer(128, 128), get_renderer(128, 128, backend="pyrender")
    cases = {
        "lean_fps": (lean, scene, poses, 1),
        "lean_k32_fps": (lean, scene, poses, 32),
        "pyrender_fps": (pyr, scene, poses[: max(frames // 3, 30)], 1),
    }
    print(json.dumps({name: wall for name, (wall, _) in _interleaved_fps(cases, 2).items()}))


def thread_effect(frames: int, cycles: int = 2) -> dict:
    """Corridor 128 px fps per LP_NUM_THREADS setting, one fresh process per setting and cycle;
    the settings alternate (``cycles`` times) and the best of each is kept."""
    settings = {"default": None, "LP_NUM_THREADS=1": "1", "LP_NUM_THREADS=0": "0"}
    out: dict = {"cpu_count": os.cpu_count(), "cycles": cycles}
    for _ in range(cycles):
        for key, setting in settings.items():
            env = dict(os.environ)
            env.pop("LP_NUM_THREADS", None)
            if setting is not None:
                env["LP_NUM_THREADS"] = setting
            proc = subprocess.run(
                [sys.executable, __file__, "--worker", "threads", "--frames", str(frames)],
                capture_output=True,
                text=True,
                env=env,
                timeout=600,
            )
            if proc.returncode != 0:
                out[key] = {"error": proc.stderr.strip().splitlines()[-1:]}
                continue
            rates = json.loads(proc.stdout.strip().splitlines()[-1])
            best = out.setdefault(key, {})
            for name, value in rates.items():
                best[name] = max(best.get(name, 0.0), value)
    if "lean_fps" in out.get("default", {}):
        for key in ("LP_NUM_THREADS=1", "LP_NUM_THREADS=0"):
            if "lean_fps" in out.get(key, {}):
                out[key]["lean_ratio_to_default"] = round(out[key]["lean_fps"] / out["default"]["lean_fps"], 2)
                out[key]["lean_k32_ratio_to_default"] = round(
                    out[key]["lean_k32_fps"] / out["default"]["lean_k32_fps"], 2
                )
    return out


# ---------------------------------------------------------------------------------------- MiniWorld
def _miniworld_worker() -> None:
    """Worker loop: JSON commands on stdin, replies on the original stdout (MiniWorld's prints go to stderr)."""
    proto = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    try:
        import pyglet  # noqa: PLC0415 - optional benchmark dependency

        if os.environ.get("PYOPENGL_PLATFORM") == "egl":
            pyglet.options["headless"] = True  # before miniworld imports pyglet.gl (no X display)
        import gymnasium as gym  # noqa: PLC0415
        import miniworld  # noqa: F401, PLC0415 - registers the MiniWorld-* environments
    except Exception as exc:  # ImportError, or pyglet failing to find a GL platform
        proto.write(json.dumps({"error": f"{type(exc).__name__}: {exc}"}) + "\n")
        proto.flush()
        return
    proto.write(json.dumps({"ready": True, "miniworld": miniworld.__file__, "pyglet": pyglet.version}) + "\n")
    proto.flush()
    envs = {}
    rng = np.random.default_rng(0)
    for line in sys.stdin:
        cmd = json.loads(line)
        key = (cmd["env"], cmd["size"])
        if key not in envs:
            env = gym.make(cmd["env"], obs_width=cmd["size"], obs_height=cmd["size"])
            env.reset(seed=0)
            for _ in range(20):  # warm-up
                env.step(int(rng.integers(env.action_space.n)))
            envs[key] = env
        env = envs[key]

        def run(env=env, steps=cmd["steps"]):
            for _ in range(steps):
                _, _, term, trunc, _ = env.step(int(rng.integers(env.action_space.n)))
                if term or trunc:
                    env.reset()

        wall, cpu = _timed(run)
        proto.write(json.dumps({"steps_per_s": cmd["steps"] / wall, "cpu_steps_per_s": cmd["steps"] / cpu}) + "\n")
        proto.flush()


def miniworld_comparison(miniworld_path: str | None, steps: int, reps: int) -> dict:
    env = dict(os.environ)
    if miniworld_path:
        env["PYTHONPATH"] = os.pathsep.join(
            [miniworld_path] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
        )
    errors = tempfile.TemporaryFile(mode="w+")
    proc = subprocess.Popen(
        [sys.executable, __file__, "--worker", "miniworld"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=errors,
        text=True,
        env=env,
    )
    try:
        line = proc.stdout.readline()
        if not line:
            proc.wait(timeout=60)
            errors.seek(0)
            tail = errors.read().strip().splitlines()[-1:]
            line = json.dumps({"error": f"the MiniWorld worker exited ({proc.returncode}): {tail}"})
        hello = json.loads(line)
        if "error" in hello:
            msg = f"skipped: miniworld is not usable here ({hello['error']}); see the module docstring"
            logger.warning(msg)
            return {"skipped": msg}

        def ask(name, size):
            proc.stdin.write(json.dumps({"env": name, "size": size, "steps": steps}) + "\n")
            proc.stdin.flush()
            return json.loads(proc.stdout.readline())

        scene = make_scene("corridor")
        poses = scene.test_poses(steps, np.random.default_rng(0))
        out = {"worker": hello, "steps": steps, "reps": reps}
        for size in (64, 128):
            r = get_renderer(size, size)
            _render_all(r, scene, poses[:32], 32)
            rates = {name: [] for name in MINIWORLD_ENVS} | {"corridor_lean": [], "corridor_lean_k32": []}
            for _ in range(reps):  # interleaved: MiniWorld, corridor, MiniWorld, corridor batch
                for name in MINIWORLD_ENVS:
                    rates[name].append(ask(name, size)["steps_per_s"])
                    key, k = ("corridor_lean", 1) if name == MINIWORLD_ENVS[0] else ("corridor_lean_k32", 32)
                    wall, _ = _timed(lambda r=r, k=k: _render_all(r, scene, poses, k))
                    rates[key].append(steps / wall)
            best = {key: round(max(v), 1) for key, v in rates.items()}
            best["ratio_corridor_to_hallway"] = round(best["corridor_lean"] / best[MINIWORLD_ENVS[0]], 2)
            best["ratio_corridor_to_fourrooms"] = round(best["corridor_lean"] / best[MINIWORLD_ENVS[1]], 2)
            best["ratio_corridor_k32_to_hallway"] = round(best["corridor_lean_k32"] / best[MINIWORLD_ENVS[0]], 2)
            out[str(size)] = best
        out["ratio_at_128"] = out["128"]["ratio_corridor_to_hallway"]
        return out
    finally:
        proc.stdin.close()
        proc.wait(timeout=60)
        errors.close()


# ---------------------------------------------------------------------------------------- generation
def generation_rates(frames: int) -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            cfg = GenerateConfig(
                family="corridor",
                split="train",
                frames=frames,
                size=128,
                workers=workers,
                out=Path(tmp) / f"w{workers}",
                progress=False,
            )
            wall, _ = _timed(lambda cfg=cfg: generate_dataset(cfg))
            out[f"workers_{workers}_fps"] = round(frames / wall, 1)
    out["speedup"] = round(out["workers_2_fps"] / out["workers_1_fps"], 2)
    out["frames"] = frames
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200, help="lean frames per family and size")
    parser.add_argument("--pyrender-frames", type=int, default=100, help="pyrender frames per family and size")
    parser.add_argument("--reps", type=int, default=3, help="interleaved repetitions (best is kept)")
    parser.add_argument(
        "--miniworld-steps", type=int, default=300, help="MiniWorld steps (and corridor frames) per rep"
    )
    parser.add_argument("--miniworld-path", default=None, help="extra sys.path entry holding miniworld and pyglet<2")
    parser.add_argument("--gen-frames", type=int, default=0, help="frames per generated dataset (0: skip)")
    parser.add_argument("--worker", choices=("miniworld", "threads"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker == "miniworld":
        _miniworld_worker()
        return
    if args.worker == "threads":
        _thread_worker(args.frames)
        return
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    load_before = os.getloadavg()
    result = {"platform": G.gl_platform(), "cpu_count": os.cpu_count(), "loadavg_1min_before": round(load_before[0], 2)}
    logger.info("render rates")
    rates = render_rates(args.frames, args.pyrender_frames, args.reps)
    result["render_fps"], result["render_cpu_fps"] = rates["fps"], rates["cpu_fps"]
    result["speedup_lean_over_pyrender"] = {
        f: {s: round(rates["fps"]["lean"][f][s] / rates["fps"]["pyrender"][f][s], 2) for s in rates["fps"]["lean"][f]}
        for f in rates["fps"]["lean"]
    }
    logger.info("batch rates")
    result["batch_128"] = batch_rates(max(args.frames, 64), args.reps)
    logger.info("pixel difference")
    result["pixels_lean_vs_pyrender"] = pixel_difference()
    logger.info("frame split")
    result["frame_split_ms"] = frame_split(min(args.frames, 160))
    logger.info("llvmpipe threads")
    result["llvmpipe_threads"] = thread_effect(min(args.frames, 150))
    logger.info("MiniWorld")
    result["miniworld"] = miniworld_comparison(args.miniworld_path, args.miniworld_steps, args.reps)
    if args.gen_frames > 0:
        logger.info("generation")
        result["generate"] = generation_rates(args.gen_frames)
    result["loadavg_1min_after"] = round(os.getloadavg()[0], 2)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
