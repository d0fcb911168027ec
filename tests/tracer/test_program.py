"""The shader source: one definition of each constant Python and GLSL share, and a lifetime for the
renderer that owns the compiled programs."""

import re

import numpy as np
import pytest

from tracer import RenderError, Renderer, load_scene, release_shared_renderer, shared_renderer, with_settings
from tracer import bvh, program, renderer as renderer_module

SHARED = program._shared_constants()


def test_shared_constants_are_defined_only_in_python():
    """Each constant Python emits is defined nowhere in the GLSL, and used there (but the 'none' kinds:
    the shader's fall-through when no other kind matches)."""
    sources = {path.name: path.read_text() for path in program.SHADER_DIR.glob("*.glsl")}
    everything = "\n".join(sources.values())
    for name in SHARED:
        definition = re.compile(rf"(#define\s+{name}\b|\bconst\s+\w+\s+{name}\s*=)")
        assert not any(definition.search(text) for text in sources.values()), name
        if not name.endswith("_NONE"):
            assert re.search(rf"\b{name}\b", everything), f"{name} is emitted but no shader uses it"


def test_every_define_reaches_the_source_once(scenes_dir):
    scene, settings = load_scene(scenes_dir / "whitted.json")
    source = program.shader_source(program.specialise(scene, settings, "compute"))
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


def test_the_shared_renderer_is_released_and_made_anew(fragment_renderer, scenes_dir):
    scene, settings = load_scene(scenes_dir / "light_point.json")
    settings = with_settings(settings, width=8, height=6)
    first = shared_renderer()
    assert shared_renderer() is first
    release_shared_renderer()
    assert first.closed and renderer_module._shared is None
    release_shared_renderer()  # nothing to release: no error
    second = shared_renderer()
    assert second is not first
    np.testing.assert_array_equal(second.render(scene, settings).image, fragment_renderer.render(scene, settings).image)
