"""synth_scenes/frames.py: rendering frames into a directory, one atomic file at a time."""

import numpy as np
import pytest

from synth_scenes import make_scene
from synth_scenes.frames import FrameJob, depth_name, encode_png, frame_complete, frame_name, render_frames


def job(scene, indices, depth=True):
    idx = np.asarray(indices)
    poses = scene.test_poses(len(idx), np.random.default_rng(0))
    return FrameJob(scene.config.to_dict(), 16, 12, 70.0, depth, idx, poses, np.ones(len(idx)))


def test_render_frames_writes_complete_frames(gl_ok, tmp_path):
    scene = make_scene("corridor")
    j = job(scene, [3, 7])
    seen = []
    assert render_frames(j, tmp_path, on_frame=seen.append) == 2
    assert seen == [3, 7]
    assert sorted(p.name for p in (tmp_path / "images").iterdir()) == ["000003.png", "000007.png"]
    assert frame_complete(tmp_path, 3, depth=True) and not frame_complete(tmp_path, 4, depth=False)
    assert frame_name(3) == "images/000003.png" and depth_name(3) == "depth/000003.png"
    (tmp_path / depth_name(7)).unlink()
    assert frame_complete(tmp_path, 7, depth=False) and not frame_complete(tmp_path, 7, depth=True)


def test_an_interrupted_frame_leaves_no_file(gl_ok, tmp_path):
    scene = make_scene("corridor")

    def hook(index):
        if index == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        render_frames(job(scene, [0, 1, 2, 3], depth=False), tmp_path, scene=scene, hook=hook)
    assert sorted(p.name for p in (tmp_path / "images").iterdir()) == ["000000.png", "000001.png"]


def test_png_encoding_is_deterministic_and_lossless():
    rgb = np.random.default_rng(0).integers(0, 256, (5, 7, 3), dtype=np.uint8)
    assert encode_png(rgb) == encode_png(rgb.copy())
    d = np.arange(35, dtype=np.uint16).reshape(5, 7) * 1000
    assert encode_png(d) != encode_png(d + 1)


def test_job_shapes_are_checked():
    with pytest.raises(ValueError, match="FrameJob needs"):
        FrameJob({"family": "room"}, 8, 8, 70.0, False, np.arange(2), np.zeros((3, 4, 4)), np.ones(2))
