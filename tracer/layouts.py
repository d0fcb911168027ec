"""Texel layouts of the scene textures, one table each: which field of an entry sits in which texel and
components. tracer/program.py packs the texels by these tables, and the shader's structs and loaders
(``Material load_material(int index)``, ...) are written from them (``glsl``, spliced in after
common.glsl), so the two cannot drift apart. Also the order of lights, whose ordinals select their
sample scrambles, and the #defines that number them.

The sphere table (centre, radius in one texel, read whole by the traversals) and the BVH's records (bit
fields, tracer/bvh.py) are not tables of fields and are laid out where they are made.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

LIGHT_ORDER = ("point", "spot", "sun", "area")
COMPONENTS = "xyzw"
WIDTHS = {"float": 1, "int": 1, "uint": 1, "bool": 1, "vec3": 3}


def ordered_lights(scene) -> list:
    """Lights in the order both renderers visit them: by type (LIGHT_ORDER), then as in the scene."""
    return [light for kind in LIGHT_ORDER for light in scene.lights if light.type == kind]


@dataclass(frozen=True)
class Field:
    glsl_type: str   # float and vec3 as stored; int, uint and bool stored as floats (bool: 1.0 or 0.0)
    name: str

    @property
    def width(self) -> int:
        return WIDTHS[self.glsl_type]

    def read(self, texel: str, first: int) -> str:
        """GLSL reading this field from components ``first``... of the vec4 ``texel``."""
        value = f"{texel}.{COMPONENTS[first:first + self.width]}"
        return {"int": f"int({value})", "uint": f"uint({value})", "bool": f"{value} > 0.5"}.get(self.glsl_type,
                                                                                                  value)


@dataclass(frozen=True)
class Record:
    """An entry of ``texels`` RGBA32F texels, each texel's fields filling its components in order."""
    struct: str                 # the GLSL struct, loaded by load_<struct in snake case>
    texels: tuple[str, ...]     # per texel, its fields as GLSL declares them: "vec3 position, float radius"
    first_texel: str            # GLSL: entry `index`'s first texel ({texels}: the record's texel count)

    @property
    def loader(self) -> str:
        return "load_" + re.sub(r"(?<!^)(?=[A-Z])", "_", self.struct).lower()

    def places(self) -> list[tuple[Field, int, int]]:
        """(field, texel, first component) of each field, in struct order."""
        placed = []
        for texel, declarations in enumerate(self.texels):
            first = 0
            for declaration in declarations.split(","):
                field = Field(*declaration.split())
                placed.append((field, texel, first))
                first += field.width
            assert first <= 4, f"{self.struct}: texel {texel} holds more than four components"
        return placed

    def pack(self, values: dict) -> np.ndarray:
        """(entries * texels, 4) float32 from each field's values (name -> one value or vector per entry)."""
        places = self.places()
        assert set(values) == {field.name for field, _, _ in places}, f"{self.struct}: {sorted(values)}"
        count = len(next(iter(values.values())))
        texels = np.zeros((count, len(self.texels), 4))
        for field, texel, first in places:
            column = np.asarray(values[field.name], dtype=np.float64).reshape(count, field.width)
            texels[:, texel, first:first + field.width] = column
        return texels.reshape(-1, 4).astype(np.float32)

    def pack_each(self, entries: list[dict]) -> np.ndarray:
        """``pack`` from one dict of field values per entry."""
        names = entries[0].keys() if entries else [field.name for field, _, _ in self.places()]
        return self.pack({name: [entry[name] for entry in entries] for name in names})

    def glsl(self, reader: str) -> str:
        members = " ".join(f"{field.glsl_type} {field.name};" for field, _, _ in self.places())
        base = self.first_texel.format(texels=len(self.texels))
        fetches = "".join(f"    vec4 t{k} = {reader}(base + {k});\n" for k in range(len(self.texels)))
        reads = ", ".join(field.read(f"t{texel}", first) for field, texel, first in self.places())
        return (f"struct {self.struct} {{ {members} }};\n"
                f"{self.struct} {self.loader}(int index) {{\n    int base = {base};\n{fetches}"
                f"    return {self.struct}({reads});\n}}\n")


@dataclass(frozen=True)
class Texture:
    """A scene texture: its GLSL reader ``vec4 reader(int index)`` and the records it holds. With an
    image, SCENE_TEXELS (common.glsl) declares the reader; without, it fetches from one row."""
    reader: str
    sampler: str
    records: tuple[Record, ...]
    image: tuple[str, str, str] | None = None   # image uniform, its unit's #define, the width's #define
    condition: str = ""                          # the #if under which the shader has it

    def glsl(self) -> str:
        if self.image:
            reader = f"SCENE_TEXELS({self.reader}, {self.sampler}, {', '.join(self.image)})\n"
        else:
            reader = (f"uniform sampler2D {self.sampler};\nvec4 {self.reader}(int index) "
                      f"{{ return texelFetch({self.sampler}, ivec2(index, 0), 0); }}\n")
        text = reader + "".join(record.glsl(self.reader) for record in self.records)
        return f"#if {self.condition}\n{text}#endif\n" if self.condition else text


MATERIAL = Record("Material", ("vec3 color, float ka", "vec3 specular_color, float ks", "vec3 emission, float kd",
                               "float kr, float kt, float ior, float shininess",
                               "float roughness, int fresnel_kind, float pass_index"), "{texels} * index")
# Per light: intensity in W/sr, irradiance in W/m^2, radiance in W/(m^2 sr); a spot's smooth width and
# half angle in cosine; an area light's direction is the one it emits along.
LIGHTS = {
    "point": Record("PointLight", ("vec3 position, float radius", "vec3 intensity"),
                    "OFFSET_POINT + {texels} * index"),
    "spot": Record("SpotLight", ("vec3 position, float radius", "vec3 direction, float cos_half_angle",
                                 "vec3 intensity, float smooth_width"), "OFFSET_SPOT + {texels} * index"),
    "sun": Record("SunLight", ("vec3 to_sun, float tan_half_angle", "vec3 irradiance"),
                  "OFFSET_SUN + {texels} * index"),
    "area": Record("AreaLight", ("vec3 position, bool disk", "vec3 direction, float size_u",
                                 "vec3 axis_u, float size_v", "vec3 radiance, float area"),
                   "OFFSET_AREA + {texels} * index"),
}
# A large sphere (tracer/program.py, split_spheres): its point nearest the scene and the outward normal
# there, its flags as the sphere table's (VISIBLE_* and HOLDOUT_FLAG bits) and its object pass index.
LARGE_SPHERE = Record("LargeSphere", ("vec3 anchor, float radius", "vec3 normal, int material",
                                      "uint flags, float object_index"), "{texels} * index")

TEXTURES = (
    Texture("material_texel", "u_materials", (MATERIAL,),
            ("u_material_image", "MATERIAL_IMAGE_UNIT", "MATERIAL_TEX_WIDTH")),
    Texture("light_texel", "u_lights", tuple(LIGHTS[kind] for kind in LIGHT_ORDER),
            ("u_light_image", "LIGHT_IMAGE_UNIT", "LIGHT_TEX_WIDTH")),
    Texture("large_sphere_texel", "u_large_spheres", (LARGE_SPHERE,), condition="N_LARGE > 0"),
)


def glsl() -> str:
    """The scene textures' readers, structs and loaders, as the shader includes them."""
    return "// Generated by tracer/layouts.py: the scene textures' readers, structs and loaders.\n" + "".join(
        texture.glsl() for texture in TEXTURES)


def light_defines(counts: dict) -> dict:
    """Per light type, in LIGHT_ORDER: FIRST_<TYPE>, the ordinal of its first light (lights are numbered
    across types), and OFFSET_<TYPE>, its first texel in the light texture; N_LIGHTS, their number;
    ``counts``: lights per type."""
    defines, ordinal, offset = {}, 0, 0
    for kind in LIGHT_ORDER:
        defines[f"FIRST_{kind.upper()}"], defines[f"OFFSET_{kind.upper()}"] = ordinal, offset
        ordinal += counts[kind]
        offset += len(LIGHTS[kind].texels) * counts[kind]
    return {**defines, "N_LIGHTS": ordinal}
