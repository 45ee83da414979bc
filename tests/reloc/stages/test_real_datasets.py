"""``reloc train -> score -> evaluate`` on fixture trees in the exact layouts of the real datasets.

Each tree is generated here (tiny images whose pattern follows the camera centre, poses from a seeded
generator) in the layout its dataset ships or its authors' code reads: 7-Scenes (original and VaPoR's
rearrangement), Cambridge Landmarks (and VaPoR's camera-to-world Cambridge-format export), the
ambiguous relocalization set (the authors' code spelling and their README's, with ``camera.yaml``),
VaPoR's ceiling set (under its name and the old alias ``ceiling``) and a ``posefile`` folder. The
ground truth that ``reloc score`` writes must equal the generated camera-to-world poses, whatever
convention the tree stores them in.
"""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
import torch

from reloc.cli import main as cli
from reloc.datasets import load_pose_dataset
from reloc.datasets.conventions import centre_quaternion_from_world_from_cam
from reloc.datasets.pose_files import read_pose_file, write_pose_file
from reloc.geometry import make_pose, so3_exp
from synth_scenes import GenerateConfig, RenderingUnavailable, generate_dataset

pytestmark = [
    pytest.mark.filterwarnings("ignore::reloc.diagnostics.LatentCollapseWarning"),
    pytest.mark.usefixtures("one_thread"),
]

TRAIN, TEST = 12, 6


def poses(n: int, seed: int) -> np.ndarray:
    """(n, 4, 4) camera-to-world poses: centres in a 2 m box, rotations up to ~0.6 rad."""
    g = torch.Generator().manual_seed(seed)
    u = torch.rand(n, 3, generator=g, dtype=torch.float64)
    R = so3_exp(0.6 * (torch.rand(n, 3, generator=g, dtype=torch.float64) - 0.5))
    return make_pose(R, 2 * u).numpy()


def image(T: np.ndarray, h: int, w: int) -> np.ndarray:
    """uint8 (h, w, 3) RGB sinusoids whose phases are the camera centre."""
    yy, xx = np.meshgrid(np.linspace(0, 1, h), np.linspace(0, 1, w), indexing="ij")
    a, b, c = T[:3, 3] / 2
    rgb = np.stack(
        [
            0.5 + 0.4 * np.sin(2 * math.pi * (xx + a)),
            0.5 + 0.4 * np.sin(2 * math.pi * (yy + b)),
            0.5 + 0.4 * np.cos(2 * math.pi * (xx + yy) * (0.5 + c)),
        ],
        axis=-1,
    )
    return (rgb * 255).round().astype(np.uint8)


def write_image(path, T, h=30, w=40) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), cv2.cvtColor(image(T, h, w), cv2.COLOR_RGB2BGR))


def qline(T: np.ndarray, frame: str = "world_from_cam") -> str:
    """'x y z qw qx qy qz' of one pose, the quaternion of ``frame``."""
    c, q = centre_quaternion_from_world_from_cam(T[None], frame)
    return " ".join(f"{v:.12g}" for v in (*c[0], *q[0]))


def split_poses():
    return {"train": poses(TRAIN, 0), "test": poses(TEST, 1)}


# -- trees in the real layouts: each returns (root, scene, options, {split: {name: world_from_cam}}) -----


def seven_scenes_original(tmp):
    scene = tmp / "chess"
    scene.mkdir(parents=True)
    (scene / "TrainSplit.txt").write_text("sequence1\nsequence2\n")
    (scene / "TestSplit.txt").write_text("sequence3\n")
    seqs = {"train": ("seq-01", "seq-02"), "test": ("seq-03",)}
    expected = {}
    for split, T in split_poses().items():
        expected[split] = {}
        for i, pose in enumerate(T):
            seq = seqs[split][i % len(seqs[split])]
            frame = f"frame-{i:06d}"
            (scene / seq).mkdir(exist_ok=True)
            np.savetxt(scene / seq / f"{frame}.pose.txt", pose, fmt="%.9e", delimiter="\t")
            write_image(scene / seq / f"{frame}.color.png", pose, 30, 40)
            expected[split][f"{seq}/{frame}.color.png"] = pose
    return tmp, "chess", {}, expected


def seven_scenes_vapor(tmp):
    expected = {}
    for split, T in split_poses().items():
        expected[split] = {}
        seq = "seq-01" if split == "train" else "seq-03"
        d = tmp / "fire" / split / seq
        d.mkdir(parents=True)
        for i, pose in enumerate(T):
            np.savetxt(d / f"frame-{i:06d}.pose.txt", pose, fmt="%.9e")
            write_image(d / f"frame-{i:06d}.color.png", pose, 30, 40)
            expected[split][f"{seq}/frame-{i:06d}.color.png"] = pose
    return tmp, "fire", {}, expected


CAMBRIDGE_HEADER = "Visual Landmark Dataset V1\nImageFile, Camera Position [X Y Z W P Q R]\n\n"


def cambridge(tmp):
    scene = tmp / "ShopFacade"
    expected = {}
    for split, T in split_poses().items():
        expected[split], lines = {}, []
        for i, pose in enumerate(T):
            name = f"seq{1 if split == 'train' else 2}/frame{i + 1:05d}.png"
            write_image(scene / name, pose, 27, 48)  # 16:9 like the real 1920 x 1080 frames
            lines.append(f"{name} {qline(pose, 'cam_from_world')}")  # the original files: world->camera q
            expected[split][name] = pose
        (scene / f"dataset_{split}.txt").write_text(CAMBRIDGE_HEADER + "\n".join(lines) + "\n")
    return tmp, "ShopFacade", {}, expected


def cambridge_vapor_export(tmp):
    """VaPoR's prepare_scene_for_caffe.py: Cambridge-format files of the ambiguous set, c2w quaternions."""
    scene = tmp / "blue_chairs"
    expected = {}
    for split, T in split_poses().items():
        expected[split], lines = {}, []
        for i, pose in enumerate(T):
            name = f"{split}/seq0{0 if split == 'train' else 3}/rgb_matched/frame-color-{i:04d}.png"
            write_image(scene / name, pose, 40, 24)
            lines.append(f"{name} {qline(pose, 'world_from_cam')}")
            expected[split][name] = pose
        header = "AmbiguousReloc dataset blue_chairs\nImageFile, Camera Position [X Y Z W P Q R]\n\n"
        (scene / f"dataset_{split}.txt").write_text(header + "\n".join(lines) + "\n")
    return tmp, "blue_chairs", {"quaternion": "world_from_cam"}, expected


CAMERA_YAML = """image_width: 24
image_height: 40
camera_matrix:
  rows: 3
  cols: 3
  data: [30.0, 0.0, 11.5, 0.0, 30.0, 19.5, 0.0, 0.0, 1.0]
"""


def ambiguous(tmp, *, readme_spelling: bool = False):
    tmp.mkdir(parents=True, exist_ok=True)
    (tmp / "camera.yaml").write_text(CAMERA_YAML)
    expected = {}
    for split, T in split_poses().items():
        expected[split] = {}
        folder = split.capitalize() if readme_spelling else split
        images = "rgb" if readme_spelling else "rgb_matched"
        seqs = ("seq00", "seq01") if split == "train" else ("seq03",)
        rows: dict[str, list[str]] = {s: [] for s in seqs}
        for i, pose in enumerate(T):
            seq = seqs[i % len(seqs)]
            c, q = centre_quaternion_from_world_from_cam(pose[None])
            rows[seq].append(", ".join(str(v) for v in (int(seq[3:]), i, *q[0], *c[0])))  # q first, then t
            write_image(tmp / "meeting_table" / folder / seq / images / f"frame-color-{i:04d}.png", pose, 40, 24)
            expected[split][f"{seq}/{images}/frame-color-{i:04d}.png"] = pose
        for seq, lines in rows.items():
            (tmp / "meeting_table" / folder / seq / f"poses_{seq}.txt").write_text("\n".join(lines) + "\n")
    return tmp, "meeting_table", {}, expected


def vapor_ceiling(tmp):
    expected = {}
    for split, T in split_poses().items():
        expected[split] = {}
        seqs = ("0", "1") if split == "train" else ("2",)
        rows: dict[str, list[str]] = {s: [] for s in seqs}
        for i, pose in enumerate(T):
            seq = seqs[i % len(seqs)]
            c, q = centre_quaternion_from_world_from_cam(pose[None])
            rows[seq].append(" ".join(str(v) for v in (seq, i, *c[0], *q[0])))  # t first, then q
            write_image(tmp / "ceiling" / split / seq / "images" / f"{i:06d}.jpg", pose, 30, 40)
            expected[split][f"{seq}/images/{i:06d}.jpg"] = pose
        for seq, lines in rows.items():
            (tmp / "ceiling" / split / seq / "poses.txt").write_text("\n".join(lines) + "\n")
    return tmp, "ceiling", {}, expected


def posefile(tmp):
    expected = {}
    for split, T in split_poses().items():
        names = [f"images/{split}_{i:03d}.png" for i in range(len(T))]
        for name, pose in zip(names, T):
            write_image(tmp / "mydata" / split / name, pose, 36, 36)
        write_pose_file(tmp / "mydata" / split / "poses.txt", names, T)
        expected[split] = dict(zip(names, T))
    return tmp, "mydata", {}, expected


LAYOUTS = {
    "7scenes/original": ("7scenes", seven_scenes_original),
    "7scenes/vapor": ("7scenes", seven_scenes_vapor),
    "cambridge": ("cambridge", cambridge),
    "cambridge/vapor_c2w": ("cambridge", cambridge_vapor_export),
    "ambiguous/code": ("ambiguous", ambiguous),
    "ambiguous/readme": ("ambiguous", lambda t: ambiguous(t, readme_spelling=True)),
    "vapor_ceiling": ("vapor_ceiling", vapor_ceiling),
    "ceiling (alias)": ("ceiling", vapor_ceiling),
    "posefile": ("posefile", posefile),
}


def dataset_args(kind, root, scene, options):
    args = ["--dataset", kind, "--root", str(root), "--scene", scene]
    if options:
        args += ["--dataset-option", *(f"{k}={v}" for k, v in options.items())]
    return args


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_train_score_evaluate_end_to_end(tmp_path, layout):
    kind, build = LAYOUTS[layout]
    root, scene, options, expected = build(tmp_path / "data")
    for split in ("train", "test"):  # the loader reads the tree back in camera-to-world
        ds = load_pose_dataset(kind, root, scene, split, **options)
        assert sorted(ds.names) == sorted(expected[split])
        np.testing.assert_allclose(ds.world_from_cam, [expected[split][n] for n in ds.names], atol=1e-8)
    data = dataset_args(kind, root, scene, options)
    ckpt = tmp_path / "m.pt"
    train = ["train", *data, "--preset", "tiny", "--iterations", "5", "--out", str(ckpt), "--no-progress"]
    assert cli(train) == 0
    meta = torch.load(ckpt, map_location="cpu", weights_only=False)["meta"]
    assert meta["dataset"]["scene"] == scene and meta["data"].endswith(f"{scene}/train")
    scores = tmp_path / "scores"
    score = ["score", "--checkpoint", str(ckpt), *data, "--split", "test", "--n", "4", "--m", "4"]
    assert cli([*score, "--out", str(scores), "--no-progress"]) == 0
    names, gt = read_pose_file(scores / "ground_truth.txt")
    assert sorted(names) == sorted(expected["test"])
    np.testing.assert_allclose(gt, [expected["test"][n] for n in names], atol=1e-9)  # same poses, any convention
    samples = np.load(scores / "samples.npz")
    assert samples["samples"].shape == (TEST, 4, 4, 4) and np.isfinite(samples["uncertainty"]).all()
    out = tmp_path / "eval"
    evaluate = ["evaluate", *data, "--methods", "cvae", "hrapr", "--preset", "tiny", "--iterations", "5"]
    evaluate += ["--samples", "4", "--n", "4", "--m", "4", "--no-figures", "--no-progress", "--out", str(out)]
    assert cli(evaluate) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    per_scene = metrics["methods"]["cvae"]["scenes"] if "methods" in metrics else metrics
    text = json.dumps(per_scene)
    for key in ("median_translation_m", "spearman_translation", "spearman_rotation", "ause_translation"):
        assert key in text
    assert "auroc_ood" not in text  # real data: every frame in distribution, no OOD labels


@pytest.fixture(scope="module")
def synthetic_root(tmp_path_factory):
    """A rendered corridor: train, test and a yaw OOD set, each a synth_scenes folder."""
    root = tmp_path_factory.mktemp("synth")
    sets = {"train": {"frames": 24}, "test": {"frames": 8}, "yaw": {"split": "ood", "ood": "yaw", "levels": (0.0, 1.0)}}
    try:
        for name, kw in sets.items():
            out = root / "corridor" / name
            kw = {"split": name, "frames": 6, **kw}
            generate_dataset(GenerateConfig(family="corridor", size=32, seed=len(name), out=out, progress=False, **kw))
    except RenderingUnavailable as e:  # pragma: no cover - depends on the machine
        pytest.skip(str(e))
    return root


def test_synthetic_through_dataset_arguments_and_data(tmp_path, synthetic_root):
    """``--dataset synthetic`` reads the same frames as ``--data``; evaluating ``--data`` folders keeps its
    per-OOD-axis metrics, which real datasets do not have."""
    data = dataset_args("synthetic", synthetic_root, "corridor", {})
    ckpt = tmp_path / "m.pt"
    assert cli(["train", *data, "--preset", "tiny", "--iterations", "5", "--out", str(ckpt), "--no-progress"]) == 0
    for form in (data, ["--data", str(synthetic_root / "corridor" / "test")]):
        out = tmp_path / ("a" if form is data else "b")
        assert cli(["score", "--checkpoint", str(ckpt), *form, "--n", "4", "--m", "4", "--out", str(out)]) == 0
    names_a, gt_a = read_pose_file(tmp_path / "a" / "ground_truth.txt")
    names_b, gt_b = read_pose_file(tmp_path / "b" / "ground_truth.txt")
    assert names_a == names_b and len(names_a) == 8
    np.testing.assert_allclose(gt_a, gt_b)
    samples = [np.load(tmp_path / x / "samples.npz")["samples"] for x in ("a", "b")]
    np.testing.assert_array_equal(*samples)
    out = tmp_path / "eval"
    evaluate = ["evaluate", "--train", str(synthetic_root / "corridor" / "train"), "--methods", "cvae", "hrapr"]
    evaluate += [
        "--data",
        str(synthetic_root / "corridor" / "test"),
        "--data",
        str(synthetic_root / "corridor" / "yaw"),
    ]
    evaluate += ["--preset", "tiny", "--iterations", "5", "--samples", "4", "--n", "4", "--m", "4"]
    assert cli([*evaluate, "--pooled", "--no-figures", "--no-progress", "--out", str(out)]) == 0
    scenes = json.loads((out / "metrics.json").read_text())["methods"]["cvae"]["scenes"]
    assert scenes["yaw"]["auroc_ood"] is not None and "yaw" in scenes["pooled"]["axes"]


def test_intrinsics_follow_the_images(tmp_path):
    """The ambiguous set's camera.yaml K, fitted with the 24 x 40 images to the tiny preset's 32 px."""
    root, scene, _, _ = ambiguous(tmp_path)
    ds = load_pose_dataset("ambiguous", root, scene, "test")
    np.testing.assert_allclose(ds.intrinsics[:2, 2], [11.5, 19.5])
    small = ds.resized(32)
    assert small.images.shape == (TEST, 32, 32, 3)
    # 24 px wide -> 32 px (x 4/3), 40 -> 53 px tall, centre 32 rows kept: cy moves up by 10 px
    np.testing.assert_allclose(small.intrinsics[0, 0], 30 * 32 / 24)
    np.testing.assert_allclose(small.intrinsics[0, 2], (11.5 + 0.5) * 32 / 24 - 0.5)
    np.testing.assert_allclose(small.intrinsics[1, 2], (19.5 + 0.5) * 53 / 40 - 0.5 - 10)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--dataset", "7scenes"], "needs --root"),
        (["--root", "x", "--scene", "chess"], "need --dataset"),
        (["--dataset", "kitti", "--root", "x"], "invalid choice"),
        (["--dataset", "7scenes", "--root", "{root}", "--scene", "../chess"], "single folder name"),
        (["--dataset", "7scenes", "--root", "{root}", "--scene", "nowhere"], "no folder"),
        (["--dataset", "cambridge", "--root", "{root}", "--dataset-option", "flip=1"], "valid options: quaternion"),
        (["--data", "{root}", "--dataset", "posefile", "--root", "{root}"], "not both"),
    ],
)
def test_bad_dataset_arguments_give_one_line(tmp_path, capsys, argv, message):
    argv = [a.replace("{root}", str(tmp_path)) for a in argv]
    code = None
    try:
        code = cli(["train", *argv, "--preset", "tiny", "--out", str(tmp_path / "m.pt")])
    except SystemExit as e:  # argparse's own errors (invalid choice)
        code = e.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "m.pt").exists()


def test_refuses_names_outside_the_dataset(tmp_path, capsys):
    root, scene, _, _ = posefile(tmp_path / "data")
    (tmp_path / "secret.png").write_bytes(b"x")
    path = root / scene / "test" / "poses.txt"
    path.write_text(path.read_text() + "../../../secret.png 0 0 0 1 0 0 0\n")
    ckpt = tmp_path / "m.pt"
    train = ["train", *dataset_args("posefile", root, scene, {}), "--split", "test", "--preset", "tiny"]
    assert cli([*train, "--iterations", "2", "--out", str(ckpt)]) == 2
    err = capsys.readouterr().err
    assert "refusing image name '../../../secret.png'" in err and "poses.txt:" in err
