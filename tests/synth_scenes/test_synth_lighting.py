"""synth_scenes/lighting.py: presets, validation, symmetry of the light rig."""

import numpy as np
import pytest

from synth_scenes import LIGHTING_PRESETS
from synth_scenes.geometry import rot_y
from synth_scenes.lighting import DirectionalLightSpec, LightingPreset, check_light_scale, light_direction


def test_required_presets_exist_and_are_valid():
    for name in ("default", "dim", "warm", "moved"):
        assert name in LIGHTING_PRESETS
    for name, preset in LIGHTING_PRESETS.items():
        assert preset.name == name
        assert 1 <= len(preset.lights) <= 4
    warm = LIGHTING_PRESETS["warm"].lights[0].color
    assert warm[0] > warm[2]  # coloured
    dim, default = LIGHTING_PRESETS["dim"], LIGHTING_PRESETS["default"]
    assert sum(li.intensity for li in dim.lights) < sum(li.intensity for li in default.lights)


def _directions(preset):
    return np.array(sorted(tuple(np.round(li.direction, 9)) for li in preset.lights))


@pytest.mark.parametrize("name", ["default", "dim", "warm", "bright", "cool"])
def test_light_rig_is_invariant_under_90_degree_rotations(name):
    preset = LIGHTING_PRESETS[name]
    rotated = [
        DirectionalLightSpec(tuple(rot_y(np.pi / 2) @ li.direction), li.color, li.intensity) for li in preset.lights
    ]
    np.testing.assert_allclose(
        _directions(preset), _directions(LightingPreset("r", preset.ambient, rotated)), atol=1e-9
    )


def test_moved_breaks_the_rig_symmetry():
    moved, default = LIGHTING_PRESETS["moved"], LIGHTING_PRESETS["default"]
    assert not np.allclose(_directions(moved), _directions(default))


def test_light_direction():
    np.testing.assert_allclose(light_direction(0, 90), [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(light_direction(90, 0), [-1, 0, 0], atol=1e-12)


def test_validation():
    with pytest.raises(ValueError, match="at most 4"):
        LightingPreset("x", lights=[DirectionalLightSpec((0, -1, 0))] * 5)
    with pytest.raises(ValueError, match="direction"):
        DirectionalLightSpec((0, 0, 0))
    with pytest.raises(ValueError, match="intensity"):
        DirectionalLightSpec((0, -1, 0), intensity=-1)
    with pytest.raises(ValueError, match="color"):
        DirectionalLightSpec((0, -1, 0), color=(2, 0, 0))
    assert check_light_scale(0.15) == 0.15
    for bad in (0.0, -0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match="light_scale"):
            check_light_scale(bad)
