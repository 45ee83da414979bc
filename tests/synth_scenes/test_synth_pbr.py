"""synth_scenes/pbr.py: the pyrender backend's deterministic node order and light scaling."""

import math

import numpy as np
import pytest

from synth_scenes import make_scene
from synth_scenes.gl import import_pyrender
from synth_scenes.pbr import LAMP_EMISSION, _build_gl_scene, _sorted_scene_cls, pyrender_backend


@pytest.fixture(scope="module")
def pyrender(gl_ok):
    return import_pyrender()


def test_nodes_iterate_in_name_order_whatever_the_insertion_order(pyrender):
    rng = np.random.default_rng(0)
    names = [f"light_{i}" for i in range(4)]
    for _ in range(5):
        scene = _sorted_scene_cls()()
        for i in rng.permutation(4):
            scene.add(pyrender.DirectionalLight(intensity=1.0 + i), name=names[i])
        for kind in rng.permutation(["mesh_emissive", "mesh_diffuse"]):
            scene.add(pyrender.Mesh.from_points(np.zeros((1, 3))), name=str(kind))
        assert [n.name for n in scene.light_nodes] == names
        assert [n.name for n in scene.directional_light_nodes] == names
        assert [n.name for n in scene.mesh_nodes] == ["mesh_diffuse", "mesh_emissive"]
        assert isinstance(scene, pyrender.Scene)


def test_every_node_of_a_built_scene_has_a_unique_name(pyrender):
    gl = _build_gl_scene(make_scene("corridor"))
    names = [n.name for n in gl.scene.nodes]
    assert None not in names and len(set(names)) == len(names)
    assert [n.name for n in gl.scene.mesh_nodes] == ["mesh_diffuse", "mesh_emissive"]
    assert len(gl.scene.light_nodes) == 4


def test_light_scale_scales_every_term(pyrender):
    scene = make_scene("room")
    gl = pyrender_backend().gl_scene(scene)
    gl.set_light_scale(0.25)
    for light, base in gl.lights:
        assert light.intensity == pytest.approx(0.25 * base)
    np.testing.assert_allclose(gl.scene.ambient_light, 0.25 * np.array(scene.lighting.ambient))
    for mat, base in gl.emissive:  # the shader squares emissiveFactor: sqrt keeps the dimming linear
        np.testing.assert_allclose(np.asarray(mat.emissiveFactor) ** 2, 0.25 * np.asarray(base) ** 2)
        np.testing.assert_allclose(base, LAMP_EMISSION * scene.lighting.emission)
    gl.set_light_scale(1.0)
    assert gl.lights[0][0].intensity == pytest.approx(gl.lights[0][1])
    assert math.isclose(gl.light_scale, 1.0)
