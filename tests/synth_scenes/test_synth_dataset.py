"""synth_scenes/dataset.py: the reader and its errors."""

import json
import shutil

import numpy as np
import pytest

from synth_scenes import SynthDataset, UnsafePathError, load_dataset
from synth_scenes.dataset import FORMAT_NAME, FORMAT_VERSION, read_manifest


def copy(src, tmp_path):
    dst = tmp_path / "copy"
    shutil.copytree(src, dst)
    return dst


def edit_manifest(root, fn):
    m = json.loads((root / "manifest.json").read_text())
    fn(m)
    (root / "manifest.json").write_text(json.dumps(m))


def test_load(tiny_dataset):
    cfg, root = tiny_dataset
    ds = load_dataset(root)
    assert isinstance(ds, SynthDataset) and len(ds) == 6
    assert ds.images.shape == (6, 32, 32, 3) and ds.images.dtype == np.uint8
    assert ds.world_from_cam.shape == (6, 4, 4) and ds.world_from_cam.dtype == np.float64
    assert ds.intrinsics.shape == (3, 3)
    assert ds.depth.shape == (6, 32, 32) and ds.depth.dtype == np.float32 and ds.depth.max() > 0.1
    for key in ("split", "ood_family", "level", "distance_m", "distance_deg", "light_scale", "name"):
        assert len(ds.meta[key]) == 6, key
    assert set(ds.meta["split"]) == {"train"}
    assert ds.meta["name"][0] == "images/000000.png"
    assert ds.scene_config == cfg.scene_config()
    assert ds.manifest["format"] == FORMAT_NAME and ds.manifest["version"] == FORMAT_VERSION
    light = load_dataset(root, load_images=False)
    assert light.images is None
    np.testing.assert_array_equal(light.world_from_cam, ds.world_from_cam)


def test_errors(tiny_dataset, tmp_path):
    _, root = tiny_dataset
    with pytest.raises(FileNotFoundError, match="not found"):
        load_dataset(tmp_path / "nope")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match="no manifest.json"):
        load_dataset(empty)

    d = copy(root, tmp_path)
    edit_manifest(d, lambda m: m.update(version=99))
    with pytest.raises(ValueError, match="unsupported format version 99"):
        load_dataset(d)
    edit_manifest(d, lambda m: m.update(version=FORMAT_VERSION, format="other"))
    with pytest.raises(ValueError, match="not a synth_scenes.dataset manifest"):
        load_dataset(d)
    edit_manifest(d, lambda m: m.update(format=FORMAT_NAME, complete=False))
    with pytest.raises(ValueError, match="incomplete"):
        load_dataset(d)
    edit_manifest(d, lambda m: (m.update(complete=True), m["frames"].pop()))
    with pytest.raises(ValueError, match="incomplete dataset: 6 frames declared, 5 records"):
        load_dataset(d)
    (d / "manifest.json").write_text("{not json")
    with pytest.raises(ValueError, match="invalid JSON"):
        load_dataset(d)

    d2 = copy(root, tmp_path / "b")
    (d2 / "images" / "000003.png").unlink()
    with pytest.raises(ValueError, match="missing image images/000003.png"):
        load_dataset(d2, load_images=False)
    d3 = copy(root, tmp_path / "c")
    (d3 / "poses.txt").unlink()
    with pytest.raises(ValueError, match="no poses.txt"):
        load_dataset(d3)


@pytest.mark.parametrize("bad", ["/etc/passwd", "../secret.png", "images/../../secret.png"])
def test_manifest_names_outside_the_dataset_are_refused(tiny_dataset, tmp_path, bad):
    _, root = tiny_dataset
    d = copy(root, tmp_path)
    (tmp_path / "secret.png").write_bytes((d / "images" / "000000.png").read_bytes())
    edit_manifest(d, lambda m: m["frames"][2].update(name=bad))
    with pytest.raises(UnsafePathError, match=r"manifest\.json: frame 2: refusing image name") as info:
        load_dataset(d, load_images=False)
    assert repr(bad) in str(info.value)


@pytest.mark.parametrize("bad", ["/etc/passwd", "../secret.png"])
def test_pose_file_names_outside_the_dataset_are_refused(tiny_dataset, tmp_path, bad):
    _, root = tiny_dataset
    d = copy(root, tmp_path)
    lines = (d / "poses.txt").read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.startswith("images/000001.png"))
    lines[k] = lines[k].replace("images/000001.png", bad)
    (d / "poses.txt").write_text("\n".join(lines) + "\n")
    with pytest.raises(UnsafePathError, match=rf"poses\.txt:{k + 1}: refusing image name"):
        load_dataset(d, load_images=False)


@pytest.mark.parametrize(
    "content, match",
    [
        ("[1, 2, 3]", "not a synth_scenes.dataset manifest \\(a JSON array"),
        ('"text"', "not a synth_scenes.dataset manifest \\(a JSON string"),
        ("null", "not a synth_scenes.dataset manifest \\(a JSON null"),
        ('{\n  "format": \n}', r"manifest\.json:3: invalid JSON"),
    ],
)
def test_wrong_shape_manifest(tmp_path, content, match):
    (tmp_path / "manifest.json").write_text(content)
    with pytest.raises(ValueError, match=match) as info:
        load_dataset(tmp_path)
    assert "AttributeError" not in str(info.value)


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda m: m.update(frames=[1] * 6), "frame 0: record must be an object"),
        (lambda m: m["frames"][4].pop("world_from_cam"), "frame 4: missing keys"),
        (lambda m: m["frames"][1].update(name=7), "frame 1: name must be a string"),
        (lambda m: m["frames"][1].update(level="high"), "frame 1: level must be a number"),
        (lambda m: m["frames"][0].update(world_from_cam=[[1, 0], [0, 1]]), "frame 0: world_from_cam must be a 4x4"),
        (lambda m: m.update(width="32"), "width must be a positive integer"),
        (lambda m: m.update(intrinsics=[1, 2, 3]), "intrinsics must be a 3x3"),
        (lambda m: m.update(scene=[1]), "scene must be an object"),
        (lambda m: m.update(scene={"family": "castle"}), "invalid scene .*unknown scene family"),
        (lambda m: m.update(num_frames="6"), "6 frames declared"),
    ],
)
def test_malformed_manifest_fields_are_named(tiny_dataset, tmp_path, edit, match):
    _, root = tiny_dataset
    d = copy(root, tmp_path)
    edit_manifest(d, edit)
    with pytest.raises(ValueError, match=match):
        load_dataset(d, load_images=False)


def test_bom_and_non_utf8_manifest_name_file_and_line(tiny_dataset, tmp_path):
    _, root = tiny_dataset
    d = copy(root, tmp_path)
    data = (d / "manifest.json").read_bytes()
    (d / "manifest.json").write_bytes(b"\xef\xbb\xbf" + data)
    with pytest.raises(ValueError, match=r"manifest\.json:1: .*byte-order mark"):
        read_manifest(d)
    lines = data.split(b"\n")
    lines[5] = lines[5] + b" \xff"
    (d / "manifest.json").write_bytes(b"\n".join(lines))
    with pytest.raises(ValueError, match=r"manifest\.json:6: not UTF-8"):
        read_manifest(d)


def test_old_manifests_read_without_effects(tiny_dataset):
    """Manifests without the effect fields (every one written before them) read as 'no effect'."""
    _, root = tiny_dataset
    assert not any("effect" in f for f in read_manifest(root)["frames"])
    ds = load_dataset(root, load_images=False)
    assert list(ds.meta["effect"]) == ["none"] * len(ds) and ds.meta["effect"].dtype.kind == "U"
    assert not ds.meta["effect_level"].any() and not ds.meta["effect_seed"].any()


@pytest.mark.parametrize(
    "edit, match",
    [
        ({"effect": 3}, "effect must be a string"),
        ({"effect_level": "high"}, "effect_level must be a number"),
        ({"effect_seed": -1}, r"effect_seed must be an integer in \[0, 2\*\*63\)"),
    ],
)
def test_malformed_effect_fields_are_named(tiny_dataset, tmp_path, edit, match):
    _, root = tiny_dataset
    dst = tmp_path / "d"
    shutil.copytree(root, dst)
    m = json.loads((dst / "manifest.json").read_text())
    m["frames"][1].update(edit)
    (dst / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ValueError, match=f"frame 1: {match}"):
        read_manifest(dst)


def test_image_family_dataset_records_and_rerenders(gl_ok, tmp_path):
    """An image OOD set (``--split ood --ood noise``) stores each frame's effect, level and seed; level 0 is
    the clean render; re-rendering a frame from its stored conditions gives its stored image."""
    from synth_scenes import GenerateConfig, generate_dataset, get_renderer, make_scene
    from synth_scenes.image_ood import RenderConditions

    cfg = GenerateConfig(
        split="ood", ood="noise", levels=(0.0, 10.0), frames=2, size=16, out=tmp_path / "n", progress=False
    )
    ds = load_dataset(generate_dataset(cfg))
    assert list(ds.meta["effect"]) == ["noise"] * 4 and list(ds.meta["effect_level"]) == [0, 0, 10, 10]
    np.testing.assert_array_equal(ds.meta["ood_distance"], ds.meta["level"])
    assert len(set(ds.meta["effect_seed"].tolist())) == 4
    scene, r = make_scene(ds.scene_config), get_renderer(16, 16)
    for i in range(4):
        c = RenderConditions(
            float(ds.meta["light_scale"][i]), "noise", float(ds.meta["effect_level"][i]), int(ds.meta["effect_seed"][i])
        )
        assert r.render(scene, ds.world_from_cam[i], conditions=c).tobytes() == ds.images[i].tobytes()
    clean = r.render_many(scene, ds.world_from_cam)
    assert ds.images[:2].tobytes() == clean[:2].tobytes() and ds.images[2:].tobytes() != clean[2:].tobytes()
