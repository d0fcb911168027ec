"""NFF: every record type, NFF as the SPD writes it (tests/scenes/spd/), and errors with file and line."""

import math

import numpy as np
import pytest

from tracer import SceneError, with_settings
from tracer.nff import load_nff, parse_nff

GOOD = """# a comment
v
from 0 -10 2
at 0 0 1
up 0 0 1
angle 40
hither 0.01
resolution 64 48
b 0.1 0.2 0.3
l 5 -5 8
l -5 -5 8 0.5 0.6 0.7
f 1 0.5 0.2 0.7 0.3 20 0 1
s 0 0 1 1
f 0.9 0.9 0.9 0 0.1 200 0.9 1.5
s 2 0 1 0.5
p 3
-10 -10 0
10 -10 0
0 10 0
pp 3
0 0 0 0 0 1
1 0 0 0 0 1
0 1 0 0 0 1
c
0 0 0 1
0 0 1 1
"""
NOT_SPHERES = "not modelled (the tracer models spheres only)"


def replaced(line: int, text: str, last: int | None = None) -> str:
    """GOOD with its lines ``line`` to ``last`` (from 1; default: just ``line``) replaced by ``text``."""
    lines = GOOD.splitlines()
    lines[line - 1:last or line] = [text]
    return "\n".join(lines) + "\n"


def test_every_record_type():
    scene, settings, notes = parse_nff(GOOD)
    np.testing.assert_array_equal(scene.camera.position, [0, -10, 2])
    assert (settings.width, settings.height) == (64, 48)
    np.testing.assert_array_equal(scene.world.background, [0.1, 0.2, 0.3])
    assert len(scene.lights) == 2 and scene.lights[1].color.tolist() == [0.5, 0.6, 0.7]
    assert scene.spheres.radii.tolist() == [1.0, 0.5] and scene.spheres.materials.tolist() == [0, 1]
    glass = scene.materials[1]
    assert (glass.kd, glass.ks, glass.kr, glass.kt, glass.ior, glass.shininess) == (0, 0.1, 0.1, 0.9, 1.5, 200)
    assert notes == [f"1 cones/cylinders {NOT_SPHERES}", f"1 polygons {NOT_SPHERES}",
                     f"1 polygonal patches {NOT_SPHERES}"]
    assert scene.camera.clip_start == 0.01   # hither: the near clipping plane


def test_hither_clips_what_is_nearer():
    """A hither beyond the first sphere's front leaves only the sphere behind it; a negative one names its line."""
    from tracer import SceneError, Renderer

    near, settings, _ = parse_nff(GOOD.replace("hither 0.01", "hither 10.5"))
    far, _, _ = parse_nff(GOOD)
    with Renderer("compute") as renderer:
        settings = with_settings(settings, width=32, height=24, spp=1)
        assert not np.array_equal(renderer.render(near, settings).image, renderer.render(far, settings).image)
    with pytest.raises(SceneError, match=r"<nff>:7: hither must lie between 0"):
        parse_nff(GOOD.replace("hither 0.01", "hither -1"))


def test_angle_spans_the_centers_of_the_outermost_pixels():
    """NFF.TXT: the angle is measured from the centre of the left pixel column to that of the right one (here
    64 pixels across), not between the image's edges."""
    scene, settings, _ = parse_nff(GOOD)
    width, height = settings.width, settings.height
    _, directions = scene.camera.pinhole_rays(np.array([0.5, width - 0.5]), np.array([height / 2] * 2),
                                              width, height)
    assert math.degrees(math.acos(directions[0] @ directions[1])) == pytest.approx(40.0, abs=1e-9)
    assert scene.camera.fov_deg == pytest.approx(math.degrees(2 * math.atan(math.tan(math.radians(20)) * 64 / 63)))


def test_one_line_cone_does_not_swallow_the_next_lines():
    """The SPD writes a cone/cylinder on one line (base x y z r, apex x y z r); the two records after it stay."""
    scene, _, notes = parse_nff(replaced(24, "c 0 0 0 1 0 0 1 1\ns 5 5 5 1\ns 6 6 6 1\nc\n0 0 0 1\n0 0 2 1", last=26))
    assert scene.spheres.radii.tolist() == [1.0, 0.5, 1.0, 1.0]
    assert f"2 cones/cylinders {NOT_SPHERES}" in notes


@pytest.mark.parametrize("text, message", [
    ("c 0 0 0 1 0 0 1", "x.nff:24: a cone/cylinder's base and apex (x y z r each): expected 8 numbers, got 7"),
    ("c\n0 0 0 1\ns 0 0 5 1", "x.nff:26: the cone/cylinder at line 24: expected 4 numbers, got 5"),
])
def test_malformed_cone_names_its_line(text, message):
    with pytest.raises(SceneError) as error:
        parse_nff(replaced(24, text, last=26), "x.nff")
    assert message in str(error.value)


def test_polygon_with_a_vertex_line_missing_does_not_eat_the_next_sphere():
    with pytest.raises(SceneError) as error:
        parse_nff(replaced(16, "p 4"), "x.nff")  # its three vertex lines, then 'pp 3' as the fourth
    assert "x.nff:20: vertex 4 of 'p 4' at line 16: expected 3 numbers, got 2" in str(error.value)


def test_comments_run_from_a_hash_to_the_end_of_any_line():
    """NFF.TXT: as soon as a '#' is found, the rest of the line is a comment; whole comment lines may sit inside
    a record's data lines."""
    text = (GOOD.replace("s 0 0 1 1", "s 0 0 1 1 # the ball").replace("angle 40", "# the view\nangle 40#degrees")
            .replace("10 -10 0\n", "10 -10 0 # corner\n# between vertex lines\n\n"))
    scene, _, notes = parse_nff(text)
    assert scene.spheres.radii.tolist() == [1.0, 0.5] and len(notes) == 3


def test_opaque_fill_with_ior_zero_is_accepted():
    """The SPD writes ior 0 for opaque fills (gears, tetra, teapot, mount, lattice): it has no meaning there."""
    scene, _, _ = parse_nff(replaced(12, "f 1 0.5 0.2 0.7 0.3 20 0 0"))
    assert scene.materials[0].kt == 0 and scene.materials[0].ior > 0


def test_light_at_the_look_at_point_still_lights():
    """Strengths scale with the light's squared distance to 'at', which is 0 there: the eye's distance is the
    least used."""
    scene, _, _ = parse_nff(replaced(10, "l 0 0 1\nl 30 0 1", last=11))
    eye_to_at_squared = 10 ** 2 + 1 ** 2
    assert scene.lights[0].strength == pytest.approx(eye_to_at_squared * math.pi / 2)
    assert scene.lights[1].strength == pytest.approx(30 ** 2 * math.pi / 2)


@pytest.mark.parametrize("line, replacement, message", [
    (13, "s 0 0 1", "x.nff:13: expected 4 numbers, got 3"),
    (13, "s 0 0 one 1", "x.nff:13: not a number"),
    (12, "f 1 0.5 0.2 0.7 0.3 20 0", "x.nff:12: expected 8 numbers, got 7"),
    (10, "l 5 -5", "x.nff:10: expected 3-6 numbers"),
    (4, "look 0 0 1", "x.nff:4: expected 'at' in the viewpoint block"),
    (16, "p 2", "x.nff:16: a polygon needs an integer vertex count >= 3"),
    (9, "q 1 2 3", "x.nff:9: unknown NFF record 'q'"),
    # well-formed lines whose values the scene rejects
    (13, "s 0 0 1 -1", "x.nff:13: radius must be > 0"),
    (13, "s 0 0 1 0", "x.nff:13: radius must be > 0"),
    (13, "s nan 0 1 1", "x.nff:13: NaN or Inf"),
    (13, "s 0 0 1e16 1", "x.nff:13: the sphere reaches beyond"),
    (6, "angle 0", "x.nff:6: angle must lie between 0 and 180 degrees"),
    (6, "angle 180", "x.nff:6: angle must lie between 0 and 180 degrees"),
    (6, "angle 179.9", "x.nff:2: camera.fov_deg"),  # 179.9 between pixel centres is over 179 between edges
    (5, "up 0 10 -1", "x.nff:5: 'up' [0.0, 10.0, -1.0] is zero or parallel to the view direction"),
    (5, "up 0 0 0", "x.nff:5: 'up' [0.0, 0.0, 0.0] is zero or parallel"),
    (4, "at 0 -10 2", "x.nff:4: 'at' is the same point as 'from'"),
    (3, "from 0 -10 inf", "x.nff:3: NaN or Inf"),
    (4, "at 0 1e300 1", "x.nff:4: 'at' lies beyond"),  # its light strengths would overflow
    (10, "l 5 -1e300 8", "x.nff:10: the light lies beyond"),
    (8, "resolution inf 48", "x.nff:8: NaN or Inf"),
    (8, "resolution 64.5 48", "x.nff:8: resolution must be whole numbers of pixels"),
    (8, "resolution 1 48", "x.nff:8: resolution must be whole numbers of pixels, at least 2 across"),
    (9, "b -1 0 0", "x.nff:9: world.background: negative colour"),
    (10, "l 5 -5 8 1 -1 1", "x.nff:10: negative light colour"),
    (14, "f 0.9 0.9 0.9 0 0.1 200 0.9 0", "x.nff:14: materials[1] ('f1').ior: must be > 0"),
    (12, "f 1 0.5 0.2 0.7 0.3 0 0 1", "x.nff:12: materials[0] ('f0').shininess: must be > 0"),
])
def test_malformed_lines_and_rejected_values_name_their_line(line, replacement, message):
    with pytest.raises(SceneError) as error:
        parse_nff(replaced(line, replacement), "x.nff")
    assert message in str(error.value)


def test_truncated_record():
    with pytest.raises(SceneError, match="x.nff:27: file ends inside a record"):
        parse_nff(GOOD + "p 4\n1 2 3\n", "x.nff")


def test_a_byte_that_is_not_utf8_names_file_and_line(tmp_path):
    path = tmp_path / "x.nff"
    path.write_bytes(replaced(13, "s 0 0 1 1 \xff").encode("latin-1"))
    with pytest.raises(SceneError, match=f"^{path}:13: not UTF-8 text \\(byte 0xff\\)$"):
        load_nff(path)


# The SPD's own output (tests/scenes/spd): what each file holds and what the reader must report skipping.
SPD_FILES = {
    "balls1.nff": (10, 2, {"polygons": 1}, 0.01),
    "balls2.nff": (91, 2, {"polygons": 1}, 0.01),
    "balls3.nff": (820, 2, {"polygons": 1}, 0.01),
    "balls4_excerpt.nff": (140, 2, {"polygons": 1}, 0.01),
    "jacks.nff": (6, 1, {"cones/cylinders": 3}, 0.001),
    "rings_excerpt.nff": (12, 4, {"cones/cylinders": 12, "polygons": 1}, 1),
    "gears_excerpt.nff": (0, 2, {"polygons": 5}, 1),
    "shells_excerpt.nff": (20, 1, {}, 0.5),
}


@pytest.mark.parametrize("name", SPD_FILES)
def test_spd_files_read_and_report_exactly_what_they_skip(scenes_dir, name):
    spheres, materials, skipped, hither = SPD_FILES[name]
    scene, _, notes = load_nff(scenes_dir / "spd" / name)
    assert len(scene.spheres) == spheres and len(scene.materials) == materials
    expected = [f"{count} {kind} {NOT_SPHERES}" for kind, count in skipped.items()]
    assert notes == expected
    assert scene.camera.clip_start == hither   # the near clipping plane


@pytest.mark.parametrize("name", [name for name, facts in SPD_FILES.items() if facts[0]])
def test_spd_files_render_their_spheres(compute_renderer, scenes_dir, name):
    scene, settings, _ = load_nff(scenes_dir / "spd" / name)
    result = compute_renderer.render(scene, with_settings(settings, width=48, height=48))
    assert result.image[..., 3].max() == 1.0  # some pixel is covered by a sphere
    assert np.all(np.isfinite(result.image))


NFF_TOKENS = ["s", "p", "pp", "c", "f", "l", "b", "v", "from", "at", "up", "angle", "hither", "resolution", "#",
              "0", "-1", "1e39", "nan", "inf", "x", "3", "0.5", "1e-30", ""]


def test_mutated_nff_files_raise_scene_errors_only(scenes_dir):
    """Random token and line mutations of SPD files (fixed seed): a SceneError naming file and line, or a
    scene; never another exception."""
    import random
    sources = [(scenes_dir / "spd" / name).read_text().splitlines()[:80] for name in ("balls1.nff", "jacks.nff")]
    rng = random.Random(2026)
    rejected = 0
    for _ in range(600):
        lines = list(rng.choice(sources))
        for _ in range(rng.randint(1, 3)):
            row = rng.randrange(len(lines))
            words = lines[row].split()
            action = rng.random()
            if action < 0.4 and words:
                words[rng.randrange(len(words))] = rng.choice(NFF_TOKENS)
            elif action < 0.6:
                words.insert(rng.randrange(len(words) + 1), rng.choice(NFF_TOKENS))
            elif action < 0.8 and words:
                del words[rng.randrange(len(words))]
            else:
                lines.insert(row, " ".join(rng.choice(NFF_TOKENS) for _ in range(rng.randint(1, 8))))
                continue
            lines[row] = " ".join(words)
        try:
            parse_nff("\n".join(lines), "m.nff")
        except SceneError as error:
            assert str(error).startswith("m.nff"), error
            rejected += 1
    assert rejected > 200   # the mutations mostly break something: the test exercises the errors
