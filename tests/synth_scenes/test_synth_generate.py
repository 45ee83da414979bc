"""synth_scenes/generate.py: writing, skipping, atomicity, workers."""

import json
import logging
import math

import numpy as np
import pytest

from synth_scenes import GenerateConfig, generate_dataset, get_renderer, load_dataset, make_scene, read_pose_file
from synth_scenes import generate as gen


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
    monkeypatch.setattr(gen, "_render_all", lambda *a: pytest.fail("should have skipped"))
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
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]  # no temp/old dirs left
    other = tmp_path / "notes"
    other.mkdir()
    (other / "keep.txt").write_text("precious")
    with pytest.raises(ValueError, match="not a complete dataset"):
        generate_dataset(GenerateConfig(family="room", frames=2, size=16, out=other, progress=False))
    with pytest.raises(ValueError, match="refusing to overwrite"):
        generate_dataset(GenerateConfig(family="room", frames=2, size=16, out=other, overwrite=True, progress=False))
    assert (other / "keep.txt").read_text() == "precious"


def test_interrupted_write_leaves_nothing_readable(gl_ok, tmp_path, monkeypatch):
    out = tmp_path / "ds"
    calls = []
    real = gen._write_frame

    def flaky(*args):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        real(*args)

    monkeypatch.setattr(gen, "_write_frame", flaky)
    with pytest.raises(KeyboardInterrupt):
        generate_dataset(GenerateConfig(family="corridor", frames=6, size=16, out=out, progress=False))
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # temp dir removed
    with pytest.raises(FileNotFoundError):
        load_dataset(out)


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


def test_workers_give_the_same_dataset(gl_ok, tmp_path):
    common = dict(family="hall", split="test", frames=gen._CHUNK + 6, size=16, seed=2, progress=False)
    a = load_dataset(generate_dataset(GenerateConfig(**common, out=tmp_path / "w1")))
    b = load_dataset(generate_dataset(GenerateConfig(**common, workers=2, out=tmp_path / "w2")))
    np.testing.assert_array_equal(a.images, b.images)
    np.testing.assert_array_equal(a.world_from_cam, b.world_from_cam)
    assert a.manifest["frames"] == b.manifest["frames"]
    assert a.manifest["config_hash"] == b.manifest["config_hash"]


def test_streams_differ_between_splits_and_are_seeded(scenes):
    scene = scenes["room"]
    train = gen.plan_frames(GenerateConfig(family="room", split="train", frames=5), scene).world_from_cam
    test = gen.plan_frames(GenerateConfig(family="room", split="test", frames=5), scene).world_from_cam
    test2 = gen.plan_frames(GenerateConfig(family="room", split="test", frames=5), scene).world_from_cam
    assert not np.allclose(train, test)
    np.testing.assert_array_equal(test, test2)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(split="val"), "split must be"),
        (dict(split="ood"), "needs ood"),
        (dict(split="ood", ood="fog"), "needs ood"),
        (dict(ood="yaw"), "only apply"),
        (dict(split="ood", ood="yaw", levels=()), "non-empty"),
        (dict(frames=0), "frames"),
        (dict(size=4), "size"),
        (dict(size=(32, 16, 8)), "size"),
        (dict(workers=0), "workers"),
        (dict(yfov=0), "yfov"),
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
    assert a.digest() == GenerateConfig(family="room", frames=3, workers=2, out="x", overwrite=True).digest()
    assert a.digest() != GenerateConfig(family="room", frames=3, seed=1).digest()
    assert a.digest() == GenerateConfig(family="room", frames=3, params={"landmarks": 0}).digest()
    assert GenerateConfig(size=(64, 32)).width == 64 and GenerateConfig(size=(64, 32)).height == 32
    assert json.dumps(a.identity())
    assert not math.isnan(GenerateConfig.preset("tiny").frames)
