"""The shader source: one definition of each constant Python and GLSL share, and a lifetime for the
renderer that owns the compiled programs."""

import re

import numpy as np
import pytest

from tracer import RenderError, Renderer, load_scene, with_settings
from tracer import bvh, layouts, program

SHARED = program._shared_constants()


def test_shared_constants_are_defined_only_in_python():
    """Each constant Python emits is defined nowhere in the GLSL, and used there, by hand or in the
    generated loaders (but the 'none' kinds: the shader's fall-through when no other kind matches)."""
    sources = {path.name: path.read_text() for path in program.SHADER_DIR.glob("*.glsl")}
    sources[program.LAYOUTS_PART] = layouts.glsl()
    everything = "\n".join(sources.values())
    for name in SHARED:
        definition = re.compile(rf"(#define\s+{name}\b|\bconst\s+\w+\s+{name}\s*=)")
        assert not any(definition.search(text) for text in sources.values()), name
        if not name.endswith("_NONE"):
            assert re.search(rf"\b{name}\b", everything), f"{name} is emitted but no shader uses it"


def test_every_define_reaches_the_source_once(scenes_dir):
    scene, settings = load_scene(scenes_dir / "whitted.json")
    source = program.shader_source(program.specialise(scene, settings, "compute", program.split_spheres(scene)))
    names = re.findall(r"^#define (\w+) ", source, flags=re.MULTILINE)
    assert len(names) == len(set(names))
    assert set(SHARED) <= set(names)
    assert f"#define BVH_STACK_SIZE {bvh.STACK_SIZE}\n" in source


def test_bvh_depth_bound_leaves_room_on_the_stack():
    """A path pends at most one child per binary level; a visit writes WIDTH - 1 entries above the top."""
    assert (bvh.MAX_DEPTH - 1) + (bvh.WIDTH - 1) <= bvh.STACK_SIZE


def test_slab_slack_exceeds_the_rounding_bound():
    """bvh.glsl widens each slab by 2^-20 of its terms, claimed to exceed 3 gamma(5) in float32."""
    u = 2.0 ** -24
    gamma5 = 5 * u / (1 - 5 * u)
    assert 2.0 ** -20 > 3 * gamma5
    assert "const float SLAB_SLACK = 1.0 / 1048576.0;" in (program.SHADER_DIR / "bvh.glsl").read_text()


def test_a_closed_renderer_refuses_work(scenes_dir):
    scene, settings = load_scene(scenes_dir / "light_point.json")
    settings = with_settings(settings, width=8, height=6)
    with Renderer("compute") as renderer:
        image = renderer.render(scene, settings).image
        assert np.isfinite(image).all()
    assert renderer.closed
    with pytest.raises(RenderError, match="renderer is closed"):
        renderer.render(scene, settings)
    with pytest.raises(RenderError, match="renderer is closed"):
        renderer.close()


def _large(scene) -> list[int]:
    return program.split_spheres(scene).large.tolist()


def test_only_spheres_far_larger_than_the_rest_are_large(scenes_dir):
    """The radius-1000 ground of the Whitted scene is 67 times its scene: in the table. That of
    ground_contact (radius 10,000, 1300 times) is large, and so is a planet seen from 1 unit above it
    with only a sun beside it; a ball seen from afar stays in the table though nothing else is near."""
    assert _large(load_scene(scenes_dir / "whitted.json")[0]) == []
    assert _large(load_scene(scenes_dir / "ground_contact.json")[0]) == [0]
    assert _large(load_scene(scenes_dir / "light_sun.json")[0]) == [0]   # not the ball beside the ground
    scene, _ = load_scene(scenes_dir / "light_sun.json")
    scene.spheres.centers, scene.spheres.radii = np.array([[0.0, 0.0, -1e7]]), np.array([1e7])
    scene.spheres.materials = np.array([0])
    scene.camera.position = np.array([0.0, -1.0, 1.0])
    assert _large(scene.validate()) == [0]
    scene.spheres.centers, scene.spheres.radii = np.array([[0.0, 5.0, 1.0]]), np.array([1.0])
    assert _large(scene.validate()) == []


def test_a_large_sphere_is_framed_at_its_point_nearest_the_scene(scenes_dir):
    scene, settings = load_scene(scenes_dir / "ground_contact.json")
    split = program.split_spheres(scene)
    center, radius = scene.spheres.centers[0], scene.spheres.radii[0]
    np.testing.assert_allclose(np.linalg.norm(split.anchors[0] - center), radius, rtol=1e-15)
    np.testing.assert_allclose(split.normals[0], (split.anchors[0] - center) / radius, atol=1e-15)
    assert abs(split.anchors[0][2]) < 1e-3        # near the top of the ground, under the scene
    assert split.table.tolist() == [1]
    texels = program.pack_large_spheres(scene, program.specialise(scene, settings, "compute", split), split)
    assert texels.shape == (program.LARGE_TEXELS, 4) and texels.dtype == np.float32
    assert texels[0, 3] == radius and texels[1, 3] == scene.spheres.materials[0]


def test_scenes_without_large_spheres_compile_none_of_their_code(scenes_dir):
    with Renderer("compute") as renderer:
        for name, large in (("whitted", 0), ("ground_contact", 1)):
            scene, settings = load_scene(scenes_dir / f"{name}.json")
            spec = program.specialise(scene, settings, "compute", program.split_spheres(scene))
            assert spec.large == large
            with renderer.current():
                compiled, _ = renderer.program_for(spec)
                assert ("u_large_spheres" in compiled) == bool(large)


def glsl_function_lengths(text: str) -> dict:
    """Lines of each function defined at the top level of GLSL ``text``, from its signature to its brace."""
    lengths, name, start = {}, None, 0
    for number, line in enumerate(text.splitlines()):
        signature = re.match(r"[A-Za-z_]\w*(?:\s+\w+)*\s+(\w+)\s*\([^;]*\)\s*\{\s*$", line)
        if signature and name is None:
            name, start = signature.group(1), number
        elif line.startswith("}") and name is not None:
            lengths[name] = number - start + 1
            name = None
    return lengths


def test_glsl_functions_are_short():
    texts = {path.name: path.read_text() for path in program.SHADER_DIR.glob("*.glsl")}
    texts[program.LAYOUTS_PART] = layouts.glsl()
    lengths = {(part, name): count for part, text in texts.items()
               for name, count in glsl_function_lengths(text).items()}
    # The scan finds what it should: the ray tree's loop, a generated loader.
    assert lengths["trace.glsl", "trace"] > 40 and lengths[program.LAYOUTS_PART, "load_material"] == 9
    assert {function: count for function, count in lengths.items() if count > 60} == {}
