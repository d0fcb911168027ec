"""The scene textures' layouts (tracer/layouts.py): the shader's generated loaders read back what the
packers wrote, lights are numbered as the scene's lights are ordered, and the cache key says which source
a specialisation compiles."""

import dataclasses
import itertools
import math
import re

import numpy as np
import pytest

from tracer import layouts, load_scene, program
from tracer.scene import AreaLight, Material, PointLight, RenderSettings, SpotLight, SunLight

RNG = np.random.default_rng(22)
TEST_MAIN = """
layout(local_size_x = 1) in;
layout(std430, binding = 0) buffer Values { float values[]; };
int written = 0;
void put(float x) { values[written++] = x; }
void put(vec3 x) { put(x.x); put(x.y); put(x.z); }
void put(int x) { put(float(x)); }
void put(uint x) { put(float(x)); }
void put(bool x) { put(x ? 1.0 : 0.0); }
void main() {
"""


def random_material() -> Material:
    return Material(color=RNG.random(3), ka=RNG.random(), kd=RNG.random(), ks=RNG.random(),
                    specular_color=RNG.random(3), shininess=100 * RNG.random(), roughness=RNG.random(),
                    kr=RNG.random(), kt=RNG.random(), ior=1 + RNG.random(), fresnel=str(RNG.choice(
                        ["dielectric", "conductor", "none"])), emission=RNG.random(3),
                    pass_index=int(RNG.integers(0, 1000)))


def random_light(kind: str):
    unit = RNG.normal(size=3)
    unit /= np.linalg.norm(unit)
    common = {"color": RNG.random(3), "strength": 10 * RNG.random()}
    if kind == "point":
        return PointLight(position=RNG.normal(size=3), radius=RNG.random(), **common)
    if kind == "spot":
        return SpotLight(position=RNG.normal(size=3), direction=unit, radius=RNG.random(),
                         spot_angle_deg=180 * RNG.random(), blend=RNG.random(), **common)
    if kind == "sun":
        return SunLight(direction=unit, angle_deg=10 * RNG.random(), **common)
    axis = np.cross(unit, [0.3, 0.5, 0.8])
    return AreaLight(position=RNG.normal(size=3), direction=unit, axis_u=axis / np.linalg.norm(axis),
                     size=1 + RNG.random(2), shape=str(RNG.choice(["rectangle", "disk"])), **common)


def light_meaning(light) -> dict:
    """What each field of a light's struct means, from the scene's description (not from the packer)."""
    power = light.color * light.strength
    if light.type == "point":
        return {"position": light.position, "radius": light.radius, "intensity": power}
    if light.type == "spot":
        cos_half = math.cos(math.radians(light.spot_angle_deg) / 2)
        return {"position": light.position, "radius": light.radius, "direction": light.direction,
                "cos_half_angle": cos_half, "intensity": power, "smooth_width": light.blend * (1 - cos_half)}
    if light.type == "sun":
        return {"to_sun": -light.direction, "tan_half_angle": math.tan(math.radians(light.angle_deg) / 2),
                "irradiance": power}
    disk = light.shape == "disk"
    return {"position": light.position, "disk": disk, "direction": light.direction, "size_u": light.size[0],
            "axis_u": light.axis_u, "size_v": light.size[1], "radiance": power,
            "area": light.size[0] * light.size[1] * (math.pi / 4 if disk else 1.0)}


def material_meaning(m: Material) -> dict:
    return {**{name: getattr(m, name) for name in ("color", "ka", "specular_color", "ks", "emission", "kd",
                                                   "kr", "kt", "ior", "shininess", "roughness", "pass_index")},
            "fresnel_kind": ["dielectric", "conductor", "none"].index(m.fresnel)}


def flattened(record: layouts.Record, meanings: list[dict]) -> np.ndarray:
    """The fields' values in struct order, entry after entry, as float32: what the loaders must give."""
    return np.concatenate([np.asarray(meaning[field.name], dtype=np.float64).ravel()
                           for meaning in meanings for field, _, _ in record.places()]).astype(np.float32)


def scene_with(lights: list, materials: int = 3):
    scene, _ = load_scene("tests/scenes/whitted.json")
    scene.materials = [random_material() for _ in range(materials)]
    scene.spheres.materials = np.arange(len(scene.spheres.radii)) % materials
    scene.lights = lights
    return scene.validate()


def read_back(renderer, spec, textures: dict, loads: list[tuple[layouts.Record, int]]) -> np.ndarray:
    """Run a compute shader of the specialisation's #defines, common.glsl and the generated loaders that
    loads each (record, count) entry and writes its fields out in struct order. ``textures``: the
    sampler's name -> (texels, width)."""
    calls = "".join(f"    for (int i = 0; i < {count}; ++i) {{ {record.struct} e = {record.loader}(i); "
                    + " ".join(f"put(e.{field.name});" for field, _, _ in record.places()) + " }\n"
                    for record, count in loads)
    source = ("#version 430\n" + spec.defines() + (program.SHADER_DIR / "common.glsl").read_text()
              + layouts.glsl() + TEST_MAIN + calls + "}\n")
    total = sum(count * len(record.places()) * 3 for record, count in loads)
    with renderer.current():
        ctx = renderer.ctx
        shader = ctx.compute_shader(source)
        owned = [shader]
        for texture in layouts.TEXTURES:
            if texture.sampler not in textures:
                continue
            texels, width = textures[texture.sampler]
            rows = program.as_texture_rows(texels, width)
            gl_texture = ctx.texture((width, rows.shape[0]), 4, rows.tobytes(), dtype="f4")
            owned.append(gl_texture)
            gl_texture.use(program.TEXTURE_UNITS[texture.sampler])
            if texture.sampler in shader:
                shader[texture.sampler] = program.TEXTURE_UNITS[texture.sampler]
            if texture.image and spec.path == "compute":
                gl_texture.bind_to_image(program.IMAGE_UNITS[texture.image[1]], read=True, write=False)
        buffer = ctx.buffer(reserve=4 * total)
        owned.append(buffer)
        buffer.bind_to_storage_buffer(0)
        shader.run(1)
        values = np.frombuffer(buffer.read(), dtype=np.float32)
        for item in owned:
            item.release()
    return values


@pytest.mark.parametrize("path", ["compute", "fragment"])   # image loads, texel fetches
def test_generated_loaders_read_back_random_materials_and_lights(compute_renderer, path):
    lights = [random_light(kind) for kind in RNG.permutation(list(layouts.LIGHT_ORDER) * 3)]
    scene = scene_with(lights, materials=7)
    spec = dataclasses.replace(program.specialise(scene, RenderSettings(), path, program.split_spheres(scene)),
                               material_texture_width=6, light_texture_width=5)   # entries across rows
    ordered = layouts.ordered_lights(scene)
    loads = [(layouts.MATERIAL, len(scene.materials))] + [
        (layouts.LIGHTS[kind], getattr(spec, kind)) for kind in layouts.LIGHT_ORDER]
    values = read_back(compute_renderer, spec, {"u_materials": (program.pack_materials(scene), 6),
                                               "u_lights": (program.pack_lights(scene), 5)}, loads)
    expected = [flattened(layouts.MATERIAL, [material_meaning(m) for m in scene.materials])] + [
        flattened(layouts.LIGHTS[kind], [light_meaning(light) for light in ordered if light.type == kind])
        for kind in layouts.LIGHT_ORDER]
    np.testing.assert_array_equal(values[:sum(map(len, expected))], np.concatenate(expected))


def test_generated_loader_reads_back_large_spheres(compute_renderer, scenes_dir):
    scene, settings = load_scene(scenes_dir / "ground_contact.json")
    spec = dataclasses.replace(program.specialise(scene, settings, "compute", program.split_spheres(scene)),
                               large=4)
    entries = [{"anchor": RNG.normal(size=3), "radius": RNG.random(), "normal": RNG.normal(size=3),
                "material": int(RNG.integers(0, 1 << 20)), "flags": int(RNG.integers(0, 32)),
                "object_index": int(RNG.integers(0, 1000))} for _ in range(4)]
    texels = layouts.LARGE_SPHERE.pack_each(entries)
    values = read_back(compute_renderer, spec, {"u_large_spheres": (texels, len(texels))},
                       [(layouts.LARGE_SPHERE, 4)])
    np.testing.assert_array_equal(values[:4 * 10], flattened(layouts.LARGE_SPHERE, entries))


def test_a_record_packs_exactly_its_fields():
    with pytest.raises(AssertionError, match="PointLight"):
        layouts.LIGHTS["point"].pack({"position": [np.zeros(3)], "radius": [0.0]})
    texels = layouts.LIGHTS["spot"].pack_each([{"position": [1, 2, 3], "radius": 4, "direction": [5, 6, 7],
                                                "cos_half_angle": 8, "intensity": [9, 10, 11],
                                                "smooth_width": 12}])
    np.testing.assert_array_equal(texels, np.arange(1, 13, dtype=np.float32).reshape(3, 4))
    assert layouts.MATERIAL.pack_each([]).shape == (0, 4)   # a scene without materials


@pytest.mark.parametrize("counts", list(itertools.product(range(3), repeat=4)))
def test_light_ordinals_follow_the_scenes_lights_for_every_mix(counts):
    """FIRST_<TYPE> + i numbers the i-th light of a type (the shader's select_light and scramble), and
    OFFSET_<TYPE> + its texels times i is where the packer put it, whatever the types' mix and order."""
    lights = [random_light(kind) for kind, count in zip(layouts.LIGHT_ORDER, counts) for _ in range(count)]
    scene = scene_with([lights[k] for k in RNG.permutation(len(lights))])
    spec = program.specialise(scene, RenderSettings(), "compute", program.split_spheres(scene))
    defines = dict(re.findall(r"^#define (\w+) (\S+)$", spec.defines(), flags=re.MULTILINE))
    ordered, texels = layouts.ordered_lights(scene), program.pack_lights(scene)
    for kind in layouts.LIGHT_ORDER:
        of_kind = [light for light in scene.lights if light.type == kind]
        assert int(defines[f"N_{kind.upper()}"]) == len(of_kind)
        record = layouts.LIGHTS[kind]
        for i, light in enumerate(of_kind):
            assert ordered[int(defines[f"FIRST_{kind.upper()}"]) + i] is light
            base = int(defines[f"OFFSET_{kind.upper()}"]) + len(record.texels) * i
            np.testing.assert_array_equal(texels[base:base + len(record.texels)], record.pack_each(
                [light_meaning(light)]))


def _other_value(spec: program.Specialisation, name: str):
    value = getattr(spec, name)
    choices = {"path": ("compute", "fragment"), "specular": program.SPECULAR_MODELS, "accel": ("bvh", "none")}
    if name in choices:
        return next(choice for choice in choices[name] if choice != value)
    return (not value) if isinstance(value, bool) else value + 1


@pytest.mark.parametrize("name", ["whitted", "ground_contact", "area_light"])
def test_the_cache_key_decides_the_source(scenes_dir, name):
    """Equal keys give equal sources, and changing any one field of the specialisation (the key) changes
    the source: the key holds everything the source depends on and nothing it does not."""
    scene, settings = load_scene(scenes_dir / f"{name}.json")
    spec = program.specialise(scene, settings, "compute", program.split_spheres(scene))
    again = program.specialise(scene, settings, "compute", program.split_spheres(scene))
    assert again.key() == spec.key() and program.shader_source(again) == program.shader_source(spec)
    for field in dataclasses.fields(spec):
        changed = dataclasses.replace(spec, **{field.name: _other_value(spec, field.name)})
        assert changed.key() != spec.key()
        assert program.shader_source(changed) != program.shader_source(spec), field.name
