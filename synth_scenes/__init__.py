"""Procedural ambiguous scenes (corridor, room, hall) rendered off-screen with pyrender.

See ``docs/synth_scenes.md`` for conventions (world y up; ``world_from_cam`` poses with
OpenGL camera axes), the scene families, OOD test sets and the on-disk dataset format.
"""

from .config import SceneConfig
from .dataset import SynthDataset, load_dataset
from .distance import distance_to_trajectory
from .generate import GenerateConfig, generate_dataset
from .geometry import (
    intrinsics_from_fov,
    look_at,
    opencv_from_opengl,
    opengl_from_opencv,
    pose_from_xyz_yaw_pitch,
)
from .gl import RenderingUnavailable  # first: sets PYOPENGL_PLATFORM=egl if unset
from .lighting import LIGHTING_PRESETS
from .ood import OOD_FAMILIES, OODFamily, axis_distance, get_ood_family, ood_labels
from .posefile import read_pose_file, write_pose_file
from .registry import FAMILIES, make_scene
from .render import Renderer, get_renderer
from .safe_io import UnsafePathError, resolve_inside
from .scene import FreeSpaceError, Scene

__all__ = [
    "OODFamily",
    "OOD_FAMILIES",
    "get_ood_family",
    "ood_labels",
    "axis_distance",
    "FreeSpaceError",
    "UnsafePathError",
    "resolve_inside",
    "FAMILIES",
    "SceneConfig",
    "make_scene",
    "Scene",
    "LIGHTING_PRESETS",
    "Renderer",
    "get_renderer",
    "RenderingUnavailable",
    "intrinsics_from_fov",
    "look_at",
    "pose_from_xyz_yaw_pitch",
    "opencv_from_opengl",
    "opengl_from_opencv",
    "distance_to_trajectory",
    "GenerateConfig",
    "generate_dataset",
    "load_dataset",
    "SynthDataset",
    "write_pose_file",
    "read_pose_file",
]
