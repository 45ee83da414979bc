"""synth_scenes/families.py: the family classes by name."""

from synth_scenes import Scene
from synth_scenes.families import FAMILIES
from synth_scenes.registry import FAMILIES as REGISTRY_FAMILIES


def test_families():
    assert list(FAMILIES) == ["corridor", "room", "hall"]
    assert REGISTRY_FAMILIES is FAMILIES
    for name, cls in FAMILIES.items():
        assert issubclass(cls, Scene) and cls.family == name
