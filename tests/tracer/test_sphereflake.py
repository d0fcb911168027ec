"""tracer.sphereflake is the SPD's sphereflake: the spheres of its balls*.nff (tests/scenes/spd/), sphere for
sphere, and the rest of the scene as tracer.nff reads those files."""

import numpy as np
import pytest

from tracer.nff import load_nff
from tracer.sphereflake import sphereflake

# balls4_excerpt.nff holds these spheres of balls4.nff (indices from 0, in the file's order).
BALLS4_EXCERPT = np.r_[0:60, 400:460, 7361:7381]


def spd_order(level: int) -> np.ndarray:
    """For each sphere in the order balls.c writes them (depth first: a sphere, then its children's subtrees),
    its index in sphereflake(level)'s level order (the root, its 9 children, their 81, ...)."""
    starts = np.cumsum([0] + [9 ** k for k in range(level)])
    order = []

    def visit(depth: int, index: int) -> None:
        order.append(starts[depth] + index)
        if depth < level:
            for child in range(9):
                visit(depth + 1, 9 * index + child)

    visit(0, 0)
    return np.array(order)


def spheres(scene) -> np.ndarray:
    return np.column_stack([scene.spheres.centers, scene.spheres.radii])


@pytest.mark.parametrize("level", [1, 2, 3])
def test_sphereflake_is_the_spd_balls_file_sphere_for_sphere(scenes_dir, level):
    written, _, _ = load_nff(scenes_dir / "spd" / f"balls{level}.nff")
    generated = spheres(sphereflake(level)[0])[spd_order(level)]
    np.testing.assert_allclose(generated, spheres(written), rtol=0, atol=1e-6)  # the file has 6 digits


def test_sphereflake_level_4_is_balls4_sphere_for_sphere(scenes_dir):
    """The excerpt holds spheres whose parents point (nearly) along -z and +z, where balls.c turns the nine
    directions by a fixed rotation."""
    written, _, _ = load_nff(scenes_dir / "spd" / "balls4_excerpt.nff")
    generated = spheres(sphereflake(4)[0])[spd_order(4)]
    assert len(generated) == 7381
    np.testing.assert_allclose(generated[BALLS4_EXCERPT], spheres(written), rtol=0, atol=1e-6)


def test_sphereflake_scene_is_balls_as_the_nff_reader_reads_it(scenes_dir):
    """Camera, lights, background, render settings and the spheres' material (colour (1, 0.9, 0.7), not the
    floor's (1, 0.75, 0.33)): the floor polygon is the only difference."""
    written, written_settings, _ = load_nff(scenes_dir / "spd" / "balls1.nff")
    flake, settings = sphereflake(1)
    for name, value in vars(written.camera).items():
        np.testing.assert_array_equal(getattr(flake.camera, name), value, err_msg=name)
    for mine, theirs in zip(flake.lights, written.lights, strict=True):
        np.testing.assert_array_equal(mine.position, theirs.position)
        assert mine.strength == theirs.strength and mine.color.tolist() == theirs.color.tolist()
    np.testing.assert_array_equal(flake.world.background, written.world.background)
    assert len(flake.materials) == 1 and set(flake.spheres.materials) == {0}
    sphere_material = written.materials[written.spheres.materials[0]]
    for name, value in vars(sphere_material).items():
        if name != "name":
            np.testing.assert_array_equal(getattr(flake.materials[0], name), value, err_msg=name)
    assert flake.materials[0].color.tolist() == [1.0, 0.9, 0.7]
    assert settings == written_settings


# The SPD's reference statistics for balls at size 4, over the spheres alone (tests/scenes/spd/README.md:
# 263,169 eye, 175,095 reflection and 954,368 shadow rays with the floor polygon; counted without it).
SPD_SPHERE_RAYS = 786_744


def test_ray_counts_under_the_spd_rules_land_within_1_percent(compute_renderer):
    from tracer import with_settings
    from tracer.nff import SPD_RULES

    scene, settings = sphereflake(4)
    rays = compute_renderer.render(scene, with_settings(settings, **SPD_RULES)).stats["rays"]
    assert abs(rays / SPD_SPHERE_RAYS - 1.0) <= 0.01, rays
