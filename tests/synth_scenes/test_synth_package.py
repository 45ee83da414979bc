"""synth_scenes/__init__.py: the public names other packages depend on."""

import subprocess
import sys

import synth_scenes

PUBLIC = {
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
    "OODFamily",
    "OOD_FAMILIES",
    "get_ood_family",
    "ood_labels",
    "axis_distance",
    "FreeSpaceError",
    "UnsafePathError",
    "resolve_inside",
}


def test_public_names():
    assert set(synth_scenes.__all__) == PUBLIC
    for name in PUBLIC:
        assert getattr(synth_scenes, name) is not None


def test_import_is_light_and_sets_the_gl_platform():
    code = (
        "import os, sys; os.environ.pop('PYOPENGL_PLATFORM', None); import synth_scenes; "
        "print(os.environ['PYOPENGL_PLATFORM'], 'OpenGL' in sys.modules, 'pyrender' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["egl", "False", "False"]  # GL is only imported when rendering starts
