"""The benchmark's data: the mapped trajectory (training), test views and graded OOD views, rendered.

:func:`render_sets` renders, for one scene and seed, the training frames, the in-distribution test
frames and every OOD axis at its default levels (the in-distribution level of each axis is the test set
itself, so it is not rendered twice). Each frame's OOD family, level, render conditions (light scale,
image effect) and distance along its axis come from :mod:`synth_scenes.ood`; an image family's frame
seeds come from one draw of ``rng`` (made only for image families, so the other sets never change).

:func:`pixel_novelty` answers whether an axis's views differ from the mapped ones at all: for each
evaluation frame the smallest mean absolute pixel difference to any training frame. In a periodic
corridor the views beyond the mapped extent are pixel-identical to mapped views, so *no* image-based
method can detect them (AUROC 0.5 is the correct answer there): such an axis is a control, not a signal.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from reloc.evaluation.axes import IN_DISTRIBUTION, FrameLabels
from reloc.metrics import auroc
from synth_scenes import Renderer, Scene, distance_to_trajectory, get_ood_family
from synth_scenes.image_ood import RenderConditions

__all__ = ["EvalFrames", "EvalSets", "render_sets", "pixel_novelty", "axis_novelty"]


@dataclass
class EvalFrames:
    """Evaluation frames: ``world_from_cam`` (N, 4, 4), ``images`` uint8 (N, H, W, 3), ``labels``
    (:class:`~reloc.evaluation.axes.FrameLabels`), ``light_scale`` (N,), ``conditions``: the N frames'
    :class:`~synth_scenes.image_ood.RenderConditions` (light scale and image effect)."""

    world_from_cam: np.ndarray
    images: np.ndarray
    labels: FrameLabels
    light_scale: np.ndarray
    conditions: list[RenderConditions] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.world_from_cam)


@dataclass
class EvalSets:
    """Training frames (poses (T, 4, 4), images (T, H, W, 3)) and the evaluation frames of one cell."""

    train_world_from_cam: np.ndarray
    train_images: np.ndarray
    frames: EvalFrames


def render_sets(
    scene: Scene,
    renderer: Renderer,
    rng: np.random.Generator,
    *,
    train_frames: int,
    test_frames: int,
    ood_frames: int,
    ood_families: tuple[str, ...],
) -> EvalSets:
    """Render the training, test and OOD frames of ``scene`` with poses drawn from ``rng``."""
    train_T = scene.mapped_trajectory(train_frames, rng)
    train_img = renderer.render_many(scene, train_T)
    ref = scene.reference_trajectory()
    test_T = scene.test_poses(test_frames, rng)
    parts: list[tuple[str, float, np.ndarray, list[RenderConditions]]] = [
        (IN_DISTRIBUTION, 0.0, test_T, [RenderConditions()] * len(test_T))
    ]
    for name in ood_families:
        fam = get_ood_family(name)
        for level in scene.default_levels(name):
            if fam.is_in_distribution(level):
                continue
            T = scene.ood_poses(name, level, ood_frames, rng)
            codes = (int(rng.integers(2**31)),) if fam.kind == "image" else ()
            parts.append((name, float(level), T, fam.frame_conditions(level, len(T), *codes)))
    family, level, light, conds, poses, images, distance = [], [], [], [], [], [], []
    for name, lv, T, cs in parts:
        d_m, d_deg = distance_to_trajectory(T, ref)
        scale = np.array([c.light_scale for c in cs], dtype=float)
        family += [name] * len(T)
        level += [lv] * len(T)
        light.append(scale)
        conds += cs
        poses.append(T)
        images.append(renderer.render_many(scene, T, conditions=cs))
        if name == IN_DISTRIBUTION:
            distance.append(np.zeros(len(T)))
        else:
            fam = get_ood_family(name)
            distance.append(
                fam.distance(distance_m=d_m, distance_deg=d_deg, light_scale=scale, level=np.full(len(T), lv))
            )
    labels = FrameLabels.build(family, level, np.concatenate(distance))
    frames = EvalFrames(np.concatenate(poses), np.concatenate(images), labels, np.concatenate(light), conds)
    return EvalSets(train_T, train_img, frames)


def pixel_novelty(train_images: np.ndarray, images: np.ndarray, size: int = 32, chunk: int = 64) -> np.ndarray:
    """Per image (N,): the smallest mean absolute difference (grey levels, on ``size`` px block averages)
    to any training image (T, H, W, 3). 0 = some mapped view looks exactly the same."""
    if train_images.shape[1:] != images.shape[1:]:
        raise ValueError(f"image shapes differ: {train_images.shape[1:]} vs {images.shape[1:]}")

    def pooled(x: np.ndarray) -> np.ndarray:
        n, h, w, c = x.shape
        fh, fw = max(1, h // size), max(1, w // size)
        x = x[:, : h - h % fh, : w - w % fw].astype(np.float32)
        return x.reshape(n, x.shape[1] // fh, fh, x.shape[2] // fw, fw, c).mean((2, 4)).reshape(n, -1)

    ref = pooled(train_images)
    q = pooled(images)
    out = np.empty(len(q), dtype=np.float64)
    for i in range(0, len(q), chunk):
        d = np.abs(q[i : i + chunk, None, :] - ref[None]).mean(-1)  # (chunk, T)
        out[i : i + chunk] = d.min(1)
    return out


def axis_novelty(novelty: np.ndarray, labels: FrameLabels) -> dict[str, float]:
    """Per OOD axis: the AUROC of the pixel novelty for its far frames against the test frames (an
    oracle-free nearest-neighbour detector on raw pixels; about 0.5 when the views repeat mapped ones)."""
    test = labels.family == IN_DISTRIBUTION
    out = {}
    for axis in labels.axes():
        far = labels.far(axis)
        if far.any():
            sel = test | far
            out[axis] = auroc(novelty[sel], far[sel])
    return out
