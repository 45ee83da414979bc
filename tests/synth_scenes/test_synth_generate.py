"""synth_scenes/generate.py: writing, skipping, atomicity, workers."""

import ctypes
import json
import logging
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from synth_scenes import GenerateConfig, generate_dataset, get_renderer, load_dataset, make_scene, read_pose_file
from synth_scenes import generate as gen
from synth_scenes.cli import main as cli_main


def test_reader_round_trips_what_the_writer_wrote(tiny_dataset):
    cfg, root = tiny_dataset
    ds = load_dataset(root)
    names, file_poses = read_pose_file(root / "poses.txt")
    assert names == list(ds.meta["name"])
    np.testing.assert_allclose(file_poses, ds.world_from_cam, atol=1e-6)
    scene = make_scene(cfg.scene_config())
    expected = gen.plan_frames(cfg, scene).world_from_cam
    np.testing.assert_array_equal(ds.world_from_cam, expected)  # exact 4x4 in the manifest
    r = get_renderer(32, 32, cfg.yfov)
    rgb, depth = r.render(scene, expected[3], depth=True)
    np.testing.assert_array_equal(ds.images[3], rgb)  # PNG is lossless
    np.testing.assert_allclose(ds.depth[3], depth, atol=6e-4)  # millimetre PNG
    np.testing.assert_allclose(ds.intrinsics, r.K)
    m = ds.manifest
    assert m["width"] == m["height"] == 32 and m["yfov_deg"] == 70.0 and m["seed"] == 1
    assert m["scene"]["family"] == "corridor" and m["split"] == "train"
    rec = m["frames"][0]
    assert {"name", "ood_family", "level", "distance_m", "distance_deg", "light_scale", "world_from_cam"} <= set(rec)
    assert ds.meta["distance_m"].max() < 0.3


def test_rerun_skips_and_different_args_raise(tiny_dataset, monkeypatch, caplog):
    cfg, root = tiny_dataset
    stamp = (root / "manifest.json").stat().st_mtime_ns
    monkeypatch.setattr(gen, "_render_missing", lambda *a: pytest.fail("should have skipped"))
    with caplog.at_level(logging.INFO, logger="synth_scenes"):
        assert generate_dataset(cfg) == root
    assert "skipping" in caplog.text
    assert generate_dataset(GenerateConfig(**{**cfg.__dict__, "workers": 2})) == root  # workers: same result
    assert (root / "manifest.json").stat().st_mtime_ns == stamp
    with pytest.raises(ValueError, match="different arguments"):
        generate_dataset(GenerateConfig(**{**cfg.__dict__, "frames": 7}))


def test_overwrite_and_refusals(gl_ok, tmp_path):
    out = tmp_path / "ds"
    cfg = GenerateConfig(family="room", frames=3, size=16, out=out, progress=False)
    generate_dataset(cfg)
    new = GenerateConfig(family="room", frames=4, size=16, out=out, overwrite=True, progress=False)
    generate_dataset(new)
    assert len(load_dataset(out, load_images=False)) == 4
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]  # no partial/old/lock left
    other = tmp_path / "notes"
    other.mkdir()
    (other / "keep.txt").write_text("precious")
    with pytest.raises(ValueError, match="not a complete dataset"):
        generate_dataset(GenerateConfig(family="room", frames=2, size=16, out=other, progress=False))
    with pytest.raises(ValueError, match="refusing to overwrite"):
        generate_dataset(GenerateConfig(family="room", frames=2, size=16, out=other, overwrite=True, progress=False))
    assert (other / "keep.txt").read_text() == "precious"


def small(out, **kw):
    return GenerateConfig(
        **{**dict(family="corridor", split="test", frames=12, size=16, seed=5, progress=False), **kw, "out": out}
    )


class Stop(Exception):
    pass


def test_interrupt_then_resume_is_byte_identical(gl_ok, tmp_path, tree_bytes):
    ref = generate_dataset(small(tmp_path / "ref"))
    out = tmp_path / "ds"

    def stop_after_5(done, total):
        if done == 5:
            raise Stop

    with pytest.raises(Stop):
        generate_dataset(small(out, depth=False), on_frame=stop_after_5)
    assert not out.exists()
    with pytest.raises(FileNotFoundError):
        load_dataset(out)
    partial = tmp_path / "ds.partial"
    assert sorted(p.name for p in (partial / "images").iterdir()) == [f"{i:06d}.png" for i in range(5)]
    assert not (tmp_path / ".ds.lock").exists()
    calls = []
    generate_dataset(small(out), on_frame=lambda done, total: calls.append(done))
    assert calls == list(range(6, 13))  # only the 7 missing frames were rendered
    assert tree_bytes(out) == tree_bytes(ref)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "ref"]


def test_damaged_frames_in_the_partial_directory_are_rendered_again(gl_ok, tmp_path, tree_bytes, caplog):
    ref = generate_dataset(small(tmp_path / "ref"))
    out = tmp_path / "ds"

    def stop_after_6(done, total):
        if done == 6:
            raise Stop

    with pytest.raises(Stop):
        generate_dataset(small(out), on_frame=stop_after_6)
    images = tmp_path / "ds.partial" / "images"
    truncated, altered = images / "000002.png", images / "000004.png"
    truncated.write_bytes(truncated.read_bytes()[:100])  # cut short: the size no longer matches
    data = bytearray(altered.read_bytes())
    data[-20] ^= 0xFF  # same size, other bytes: only the checksum tells
    altered.write_bytes(bytes(data))
    calls = []
    with caplog.at_level(logging.WARNING, logger="synth_scenes"):
        generate_dataset(small(out), on_frame=lambda done, total: calls.append(done))
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "2 frame file(s) do not match their recorded size and SHA-256" in warnings[0]
    assert "images/000002.png, images/000004.png" in warnings[0]
    assert calls == list(range(5, 13))  # 4 frames kept, the 2 damaged and the 6 missing rendered
    assert tree_bytes(out) == tree_bytes(ref)  # byte for byte a fresh dataset, checksums.sha256 included
    assert sorted(p.name for p in out.iterdir()) == ["checksums.sha256", "images", "manifest.json", "poses.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "ref"]


def test_interrupted_ood_set_of_another_config_is_replaced(gl_ok, tmp_path, tree_bytes):
    out = tmp_path / "ds"

    def stop(done, total):
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        generate_dataset(small(out, seed=9), on_frame=stop)
    calls = []
    generate_dataset(small(out), on_frame=lambda done, total: calls.append(done))
    assert calls == list(range(1, 13))  # another config hash: nothing reused
    assert tree_bytes(out) == tree_bytes(generate_dataset(small(tmp_path / "ref")))


_SLOW_SCRIPT = """
import sys, time
from synth_scenes import GenerateConfig, generate_dataset
cfg = GenerateConfig(family="corridor", split="test", frames=60, size=16, seed=5, out=sys.argv[1], progress=False)
generate_dataset(cfg, on_frame=lambda done, total: time.sleep(0.03))
"""


def _wait_for_frames(folder, k, proc, timeout=60.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if folder.is_dir() and len([p for p in folder.iterdir() if p.suffix == ".png"]) >= k:
            return
        if proc.poll() is not None:
            pytest.fail(f"generation ended (rc {proc.returncode}) before it could be interrupted")
        time.sleep(0.01)
    pytest.fail("no frames appeared")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_killed_subprocess_resumes_byte_identical(gl_ok, tmp_path, tree_bytes, sig):
    out = tmp_path / "ds"
    proc = subprocess.Popen([sys.executable, "-c", _SLOW_SCRIPT, str(out)], stderr=subprocess.PIPE, text=True)
    _wait_for_frames(tmp_path / "ds.partial" / "images", 5, proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode != 0
    if sig == signal.SIGTERM:
        assert "Terminated" in err  # handled like Ctrl-C: raised as an exception, partial kept
    assert not out.exists()
    with pytest.raises(FileNotFoundError):
        load_dataset(out)
    have = len(list((tmp_path / "ds.partial" / "images").glob("*.png")))
    assert 5 <= have < 60
    cfg = GenerateConfig(family="corridor", split="test", frames=60, size=16, seed=5, out=out, progress=False)
    calls = []
    generate_dataset(cfg, on_frame=lambda done, total: calls.append(done))
    assert len(calls) == 60 - have
    ref = generate_dataset(GenerateConfig(**{**cfg.__dict__, "out": tmp_path / "ref"}))
    assert tree_bytes(out) == tree_bytes(ref)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "ref"]


def test_cli_sigterm_exits_143_and_resumes(gl_ok, tmp_path, tree_bytes):
    out = tmp_path / "ds"
    argv = ["generate", "--family", "room", "--split", "test", "--frames", "400", "--size", "16", "--out", str(out)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "synth_scenes.cli", *argv, "--quiet"], stderr=subprocess.PIPE, text=True
    )
    _wait_for_frames(tmp_path / "ds.partial" / "images", 5, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "terminated (rerun the same command to resume)" in err and "Traceback" not in err
    assert cli_main([*argv, "--quiet"]) == 0
    ref = tmp_path / "ref"
    assert cli_main([*argv[:-1], str(ref), "--quiet"]) == 0
    assert tree_bytes(out) == tree_bytes(ref)


class _SigtermDuringArgumentConversion:
    """A ctypes argument type whose conversion receives SIGTERM: the handler's exception comes out of a
    C call, which ctypes replaces by ``ArgumentError`` (as it did once in ``eglMakeCurrent``)."""

    @classmethod
    def from_param(cls, obj):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler raises here
        return obj


def test_sigterm_inside_a_ctypes_call_is_still_terminated():
    libc_abs = ctypes.CDLL(None).abs
    libc_abs.argtypes = [_SigtermDuringArgumentConversion]
    before = signal.signal(signal.SIGTERM, signal.SIG_DFL)  # an earlier import may have set a handler
    try:
        with pytest.raises(gen.Terminated, match="signal 15") as info:
            with gen._sigterm_as_interrupt():
                libc_abs(-3)
        assert isinstance(info.value.__cause__, ctypes.ArgumentError)  # what the C call raised
        with pytest.raises(ctypes.ArgumentError):  # without a signal an error stays what it is
            with gen._sigterm_as_interrupt():
                raise ctypes.ArgumentError("argument 1: no signal")
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    finally:
        signal.signal(signal.SIGTERM, before)


def test_stale_temp_dirs_of_dead_processes_are_cleaned(gl_ok, tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    for name in (f"ds.tmp-{dead.pid}", f"ds.old-{dead.pid}"):
        (tmp_path / name / "images").mkdir(parents=True)
    live = tmp_path / f"ds.tmp-{os.getpid()}"
    live.mkdir()
    generate_dataset(small(tmp_path / "ds", frames=2))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", live.name]


def test_bad_outputs_fail_before_any_work(gl_ok, tmp_path, monkeypatch, unwritable_dir):
    monkeypatch.setattr(gen, "make_scene", lambda *a: pytest.fail("work started"))
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="exists and is a file"):
        generate_dataset(small(tmp_path / "file"))
    with pytest.raises(ValueError, match="is a file, not a directory"):
        generate_dataset(small(tmp_path / "file" / "ds"))
    with pytest.raises(ValueError, match="cannot write to"):
        generate_dataset(small(unwritable_dir / "ds"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_bad_levels_fail_before_anything_is_written(gl_ok, tmp_path):
    with pytest.raises(ValueError, match="exceeds this corridor scene's maximum"):
        generate_dataset(small(tmp_path / "ds", split="ood", ood="unseen", levels=(0.0, 1e3)))
    assert list(tmp_path.iterdir()) == []


def test_ood_dataset_records_levels_and_distances(gl_ok, tmp_path):
    out = generate_dataset(
        GenerateConfig(
            family="corridor",
            split="ood",
            ood="light",
            levels=(1.0, 0.5, 0.15),
            frames=3,
            size=16,
            out=tmp_path / "light",
            progress=False,
        )
    )
    ds = load_dataset(out)
    assert len(ds) == 9
    np.testing.assert_allclose(ds.meta["level"], np.repeat([1.0, 0.5, 0.15], 3))
    np.testing.assert_allclose(ds.meta["light_scale"], ds.meta["level"])
    np.testing.assert_allclose(ds.meta["ood_distance"], np.abs(np.log(ds.meta["light_scale"])))
    assert set(ds.meta["ood_family"]) == {"light"} and set(ds.meta["split"]) == {"ood"}
    means = ds.images.reshape(3, 3, -1).mean(axis=(1, 2))
    assert means[0] > means[1] > means[2]
    lat = load_dataset(
        generate_dataset(
            GenerateConfig(
                family="corridor", split="ood", ood="lateral", frames=4, size=16, out=tmp_path / "lat", progress=False
            )
        ),
        load_images=False,
    )
    per_level = lat.meta["distance_m"].reshape(-1, 4).mean(axis=1)
    assert np.all(np.diff(per_level) > 0)
    assert lat.manifest["levels"] == list(make_scene("corridor").default_levels("lateral"))


def test_workers_and_shards_give_the_same_bytes(gl_ok, tmp_path, tree_bytes):
    common = dict(family="hall", split="test", frames=gen._CHUNK + 6, size=16, seed=2, depth=True, progress=False)
    a = generate_dataset(GenerateConfig(**common, out=tmp_path / "w1"))
    b = generate_dataset(GenerateConfig(**common, workers=2, out=tmp_path / "w2"))
    c = generate_dataset(GenerateConfig(**common, workers=2, shards=3, out=tmp_path / "w2s3"))
    assert tree_bytes(a) == tree_bytes(b) == tree_bytes(c)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w1", "w2", "w2s3"]


def test_streams_differ_between_splits_and_are_seeded(scenes):
    scene = scenes["room"]
    train = gen.plan_frames(GenerateConfig(family="room", split="train", frames=5), scene).world_from_cam
    test = gen.plan_frames(GenerateConfig(family="room", split="test", frames=5), scene).world_from_cam
    test2 = gen.plan_frames(GenerateConfig(family="room", split="test", frames=5), scene).world_from_cam
    assert not np.allclose(train, test)
    np.testing.assert_array_equal(test, test2)


def test_ood_streams_come_from_names_not_positions(scenes, monkeypatch):
    scene = scenes["corridor"]

    def plan(**kw):
        return gen.plan_frames(GenerateConfig(family="corridor", split="ood", frames=4, **kw), scene)

    a = plan(ood="yaw", levels=(0.0, 0.2, 0.4))
    b = plan(ood="yaw", levels=(0.4, 0.1, 0.2))  # another list: each level keeps its frames
    np.testing.assert_array_equal(a.world_from_cam[4:8], b.world_from_cam[8:12])
    np.testing.assert_array_equal(a.world_from_cam[8:12], b.world_from_cam[0:4])
    reordered = dict(reversed(list(gen.OOD_FAMILIES.items())))
    monkeypatch.setattr("synth_scenes.ood.OOD_FAMILIES", reordered)  # a family inserted or moved
    np.testing.assert_array_equal(plan(ood="yaw", levels=(0.0, 0.2, 0.4)).world_from_cam, a.world_from_cam)
    assert not np.allclose(plan(ood="pitch", levels=(0.0, 0.2, 0.4)).world_from_cam, a.world_from_cam)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(split="val"), "split must be"),
        (dict(split="ood"), "needs ood"),
        (dict(split="ood", ood="fog"), "needs ood"),
        (dict(ood="yaw"), "only apply"),
        (dict(split="ood", ood="yaw", levels=()), "non-empty"),
        (dict(split="ood", ood="yaw", levels=(0.1, 0.1)), "distinct"),
        (dict(split="ood", ood="yaw", levels=(-0.1,)), "yaw level must be a finite number >= 0"),
        (dict(split="ood", ood="light", levels=(1.0, 0.0)), "light_scale must be in"),
        (dict(split="ood", ood="yaw", levels=tuple(range(101))), "at most 100"),
        (dict(split="ood", ood="yaw", levels=(0, 1), frames=60_000), r"frames x levels = 60000 x 2 exceeds"),
        (dict(frames=0), r"frames must be an integer in \[1, 100000\]"),
        (dict(frames=100_000_000), r"frames must be an integer in \[1, 100000\], got 100000000"),
        (dict(frames=2.5), "frames must be an integer"),
        (dict(size=4), "size"),
        (dict(size=(32, 16, 8)), "size"),
        (dict(workers=0), "workers"),
        (dict(shards=0), "shards"),
        (dict(executor="dask"), "executor must be one of"),
        (dict(address="auto"), "only for executor 'ray'"),
        (dict(executor="ray", address="nowhere"), "HOST:PORT"),
        (dict(connect_timeout=0), r"connect_timeout must be a number of seconds in \(0, 3600\]"),
        (dict(connect_timeout=float("nan")), "connect_timeout must be a number of seconds"),
        (dict(connect_timeout="30"), "connect_timeout must be a number of seconds"),
        (dict(retries=-1), "retries"),
        (dict(yfov=0), "yfov"),
        (dict(seed=-1), "seed"),
        (dict(family="castle"), "unknown scene family"),
        (dict(params={"width": -1.0}), "width"),
        (dict(lighting="disco"), "lighting"),
    ],
)
def test_config_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        GenerateConfig(**kwargs)


def test_config_hash_ignores_execution_fields():
    a = GenerateConfig(family="room", frames=3)
    same = GenerateConfig(
        family="room", frames=3, workers=2, out="x", overwrite=True, shards=4, retries=0, connect_timeout=5
    )
    assert a.digest() == same.digest()
    assert a.digest() != GenerateConfig(family="room", frames=3, seed=1).digest()
    assert a.digest() == GenerateConfig(family="room", frames=3, params={"landmarks": 0}).digest()
    assert GenerateConfig(size=(64, 32)).width == 64 and GenerateConfig(size=(64, 32)).height == 32
    assert json.dumps(a.identity())
    assert a.identity()["split"] == "train" and "shards" not in a.identity()
    assert not math.isnan(GenerateConfig.preset("tiny").frames)


def test_seed_samples_the_poses_and_leaves_the_scene_alone():
    """``seed`` seeds the pose sampling only: a test or OOD set made with another seed shows the training
    set's scene; ``scene_seed`` changes the scene."""
    train = GenerateConfig(family="corridor", split="train", frames=4, size=16)
    test = GenerateConfig(family="corridor", split="test", frames=4, size=16, seed=1)
    ood = GenerateConfig(family="corridor", split="ood", ood="yaw", levels=(0.0, 1.0), frames=2, size=16, seed=7)
    assert test.scene_config() == train.scene_config() == ood.scene_config()
    assert train.scene_config().seed == gen.DEFAULT_SCENE_SEED
    scene = make_scene(train.scene_config())
    a = gen.plan_frames(GenerateConfig(family="corridor", split="test", frames=4, size=16), scene)
    b = gen.plan_frames(test, scene)
    assert not np.allclose(a.world_from_cam, b.world_from_cam)  # the seed still moves the samples
    other = GenerateConfig(family="corridor", split="test", frames=4, size=16, seed=1, scene_seed=5)
    assert other.scene_config().seed == 5 and other.digest() != test.digest()
    with pytest.raises(ValueError, match="scene_seed must be an integer"):
        GenerateConfig(family="corridor", scene_seed=None)


def test_default_scene_seed_keeps_the_hash_of_existing_datasets():
    """A set made before the scene seed was separated, with seed 0 (the documented commands), keeps its
    config hash: rerunning its command skips it instead of refusing. The hash below is what the previous
    code computed for ``GenerateConfig()``."""
    assert GenerateConfig().digest() == "76a5f7099959199d"
    assert GenerateConfig(seed=3).identity()["scene_seed"] == 0


def test_test_and_ood_sets_render_the_training_set_s_scene(gl_ok, tmp_path):
    common = dict(family="corridor", size=16, frames=2, progress=False)
    roots = [
        generate_dataset(GenerateConfig(**common, split="train", out=tmp_path / "train")),
        generate_dataset(GenerateConfig(**common, split="test", seed=1, out=tmp_path / "test")),
        generate_dataset(GenerateConfig(**common, split="ood", ood="light", levels=(1.0,), seed=2, out=tmp_path / "l")),
    ]
    scenes = [load_dataset(r).scene_config for r in roots]
    assert scenes[0] == scenes[1] == scenes[2]
