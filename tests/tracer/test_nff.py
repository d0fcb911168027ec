"""NFF: every record type, and errors with line numbers."""

import numpy as np
import pytest

from tracer import SceneError
from tracer.nff import parse_nff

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


def test_every_record_type():
    scene, settings, notes = parse_nff(GOOD)
    np.testing.assert_array_equal(scene.camera.position, [0, -10, 2])
    assert scene.camera.fov_deg == 40 and (settings.width, settings.height) == (64, 48)
    np.testing.assert_array_equal(scene.world.background, [0.1, 0.2, 0.3])
    assert len(scene.lights) == 2 and scene.lights[1].color.tolist() == [0.5, 0.6, 0.7]
    assert scene.spheres.radii.tolist() == [1.0, 0.5] and scene.spheres.materials.tolist() == [0, 1]
    glass = scene.materials[1]
    assert (glass.kd, glass.ks, glass.kr, glass.kt, glass.ior, glass.shininess) == (0, 0.1, 0.1, 0.9, 1.5, 200)
    assert notes == ["1 cones/cylinders not modelled (the tracer models spheres only)",
                     "1 polygons not modelled (the tracer models spheres only)",
                     "1 polygonal patches not modelled (the tracer models spheres only)"]


@pytest.mark.parametrize("line, replacement, message", [
    (13, "s 0 0 1", "x.nff:13: expected 4 numbers, got 3"),
    (13, "s 0 0 one 1", "x.nff:13: not a number"),
    (12, "f 1 0.5 0.2 0.7 0.3 20 0", "x.nff:12: expected 8 numbers, got 7"),
    (10, "l 5 -5", "x.nff:10: expected 3-6 numbers"),
    (4, "look 0 0 1", "x.nff:4: expected 'at' in the viewpoint block"),
    (16, "p 2", "x.nff:16: a polygon needs an integer vertex count >= 3"),
    (9, "q 1 2 3", "x.nff:9: unknown NFF record 'q'"),
    (13, "s 0 0 1 -1", "spheres[0]: radius must be > 0"),
])
def test_malformed_lines_name_their_line(line, replacement, message):
    lines = GOOD.splitlines()
    lines[line - 1] = replacement
    with pytest.raises(SceneError) as error:
        parse_nff("\n".join(lines), "x.nff")
    assert message in str(error.value)


def test_truncated_record():
    with pytest.raises(SceneError, match="file ends inside a record"):
        parse_nff(GOOD + "p 4\n1 2 3\n", "x.nff")
