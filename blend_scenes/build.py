"""Build the committed .blend scenes (run in bpy from the project root):

    PYTHONPATH=. .venv/bin/python blend_scenes/build.py [NAME ...]
    blender -b --python blend_scenes/build.py -- [NAME ...]     # with the extension installed

The committed files are saved by bpy 4.2.23, the oldest supported release, since Blender reads older files
and not newer ones (4.x cannot read the 5.0 file format): rebuild them with
`PYTHONPATH=. .venv-bpy-4.2.23/bin/python blend_scenes/build.py` (`make test-versions` makes that venv).

Every scene is described here as plain data (``SCENES``): the tests in tests/addon read the same
descriptions as the reference that the add-on's export must reproduce from the saved .blend files.
``sphereflake`` is tracer.sphereflake(4) (7,381 spheres) built as geometry-nodes instances of one sphere
mesh (``instance_spheres``); it needs the tracer importable and is skipped where build.py runs alone.
Other levels are not committed: ``build(sphereflake_spec(level), path)`` makes one (tests/bench/
cycles_sphereflake.py builds level 6 so, in a temporary file).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
if __name__ == "__main__":   # run as a script: the checkout's root holds the tracer, which SCENES needs below
    sys.path.insert(0, str(HERE.parent))

# ---- the scenes as data -----------------------------------------------------------------------------
# sphere: (centre, radius, material); light: dict as below; camera: position, look_at, lens (mm)

WHITTED_MATERIALS = {
    "ground": dict(kind="principled", base=(0.8, 0.8, 0.75), roughness=0.6, specular=0.2),
    "mirror": dict(kind="principled", base=(0.95, 0.93, 0.88), metallic=1.0, roughness=0.0),
    "glass": dict(kind="principled", base=(1.0, 1.0, 1.0), roughness=0.0, transmission=1.0, ior=1.5),
    "red": dict(kind="principled", base=(0.8, 0.1, 0.08), roughness=0.3),
    "blue": dict(kind="principled", base=(0.1, 0.2, 0.8), roughness=0.3),
    "yellow": dict(kind="principled", base=(0.85, 0.7, 0.1), roughness=0.3),
}

SCENES = {
    "whitted": dict(
        resolution=(640, 480),
        camera=dict(position=(0.0, -8.0, 1.6), look_at=(0.0, 0.0, 1.0), lens=36.0 / (2 * math.tan(math.radians(25)))),
        world=dict(color=(0.25, 0.35, 0.55), strength=1.0),
        materials=WHITTED_MATERIALS,
        spheres=[((0.0, 0.0, -1000.0), 1000.0, "ground"), ((-1.3, 0.8, 1.0), 1.0, "mirror"),
                 ((0.9, -1.2, 0.9), 0.9, "glass"), ((2.6, 1.6, 0.7), 0.7, "red"),
                 ((-3.2, -0.6, 0.5), 0.5, "blue"), ((0.6, 2.8, 0.6), 0.6, "yellow")],
        lights=[dict(type="POINT", name="Key", location=(4.0, -4.0, 6.0), color=(1.0, 0.97, 0.9),
                     energy=120.0 * 4 * math.pi, radius=0.0),
                dict(type="POINT", name="Fill", location=(-5.0, -3.0, 4.0), color=(0.8, 0.85, 1.0),
                     energy=50.0 * 4 * math.pi, radius=0.0)],
    ),
    "lights": dict(
        resolution=(480, 270),
        camera=dict(position=(0.0, -12.0, 5.0), look_at=(0.0, 0.0, 0.5), lens=35.0),
        world=dict(color=(0.02, 0.02, 0.03), strength=1.0),
        materials={"white": dict(kind="diffuse", base=(0.8, 0.8, 0.8)),
                   "grey": dict(kind="diffuse", base=(0.5, 0.5, 0.5))},
        spheres=[((0.0, 0.0, -500.0), 500.0, "grey"), ((-4.5, 0.0, 1.0), 1.0, "white"),
                 ((-1.5, 0.0, 1.0), 1.0, "white"), ((1.5, 0.0, 1.0), 1.0, "white"),
                 ((4.5, 0.0, 1.0), 1.0, "white")],
        lights=[dict(type="POINT", name="Point", location=(-4.5, -2.0, 4.0), energy=300.0, radius=0.3,
                     color=(1.0, 0.9, 0.8)),
                dict(type="SPOT", name="Spot", location=(-1.5, -3.0, 5.0), look_at=(-1.5, 0.0, 0.0),
                     energy=800.0, radius=0.1, spot_size=math.radians(40), spot_blend=0.3,
                     color=(0.8, 0.9, 1.0)),
                dict(type="SUN", name="Sun", direction=(0.3, 0.5, -1.0), strength=0.5, angle=math.radians(3)),
                dict(type="AREA", name="Square", location=(1.5, -2.0, 4.0), look_at=(1.5, 0.0, 1.0),
                     energy=200.0, shape="SQUARE", size=1.0),
                dict(type="AREA", name="Rectangle", location=(4.5, -2.0, 4.0), look_at=(4.5, 0.0, 1.0),
                     energy=150.0, shape="RECTANGLE", size=2.0, size_y=0.5),
                dict(type="AREA", name="Disk", location=(0.0, 3.0, 4.0), look_at=(0.0, 0.0, 0.0),
                     energy=100.0, shape="DISK", size=1.5),
                dict(type="AREA", name="Ellipse", location=(-3.0, 3.0, 3.0), look_at=(-3.0, 0.0, 0.0),
                     energy=100.0, shape="ELLIPSE", size=1.5, size_y=0.75)],
    ),
    "materials": dict(
        resolution=(600, 200),
        camera=dict(position=(0.0, -13.0, 2.5), look_at=(0.0, 0.0, 0.6), lens=30.0),
        world=dict(color=(0.3, 0.4, 0.6), strength=0.8),
        materials={
            "ground": dict(kind="principled", base=(0.6, 0.6, 0.6), roughness=0.8),
            "diffuse": dict(kind="principled", base=(0.8, 0.2, 0.2), roughness=1.0, specular=0.0),
            "plastic": dict(kind="principled", base=(0.1, 0.3, 0.8), roughness=0.1, specular=0.5),
            "rough_metal": dict(kind="principled", base=(0.95, 0.64, 0.54), metallic=1.0, roughness=0.4),
            "smooth_metal": dict(kind="principled", base=(0.91, 0.92, 0.92), metallic=1.0, roughness=0.0),
            "glass": dict(kind="principled", base=(1.0, 1.0, 1.0), roughness=0.0, transmission=1.0, ior=1.45),
            "emission": dict(kind="principled", base=(0.0, 0.0, 0.0), roughness=0.5,
                             emission=(1.0, 0.6, 0.2), emission_strength=3.0),
        },
        spheres=[((0.0, 0.0, -1000.0), 1000.0, "ground")]
        + [((-5.0 + 2.0 * i, 0.0, 0.8), 0.8, name) for i, name in
           enumerate(["diffuse", "plastic", "rough_metal", "smooth_metal", "glass", "emission"])],
        lights=[dict(type="SUN", name="Sun", direction=(-0.4, 0.6, -1.0), strength=3.0, angle=math.radians(1)),
                dict(type="POINT", name="Point", location=(3.0, -6.0, 5.0), energy=1500.0, radius=0.2)],
    ),
    "instances": dict(
        resolution=(480, 270),
        camera=dict(position=(0.0, -14.0, 6.0), look_at=(0.0, 0.0, 0.5), lens=35.0),
        world=dict(color=(0.2, 0.2, 0.25), strength=1.0),
        materials={"ground": dict(kind="diffuse", base=(0.7, 0.7, 0.7)),
                   "orange": dict(kind="principled", base=(0.9, 0.4, 0.1), roughness=0.4),
                   "teal": dict(kind="principled", base=(0.1, 0.6, 0.6), roughness=0.2)},
        spheres=[((0.0, 0.0, -1000.0), 1000.0, "ground")],
        # A collection of three spheres (not in the scene itself), instanced by two empties.
        collection=dict(name="Trio", spheres=[((-0.8, 0.0, 0.5), 0.5, "orange"), ((0.8, 0.0, 0.5), 0.5, "orange"),
                                              ((0.0, 0.0, 1.5), 0.5, "orange")],
                        instancers=[dict(location=(-3.0, 0.0, 0.0), rotation_z=0.0, scale=1.0),
                                    dict(location=(3.0, 1.0, 0.0), rotation_z=math.radians(90), scale=0.6)]),
        # Geometry nodes: an ico sphere instanced on the points of a line.
        geometry_nodes=dict(start=(-3.0, -3.0, 0.3), offset=(2.0, 0.0, 0.0), count=4, radius=0.3, material="teal"),
        lights=[dict(type="SUN", name="Sun", direction=(0.2, 0.6, -1.0), strength=3.0, angle=0.0)],
    ),
    "mixed": dict(
        resolution=(320, 180),
        camera=dict(position=(0.0, -9.0, 3.0), look_at=(0.0, 0.0, 0.5), lens=35.0),
        world=dict(color=(0.1, 0.1, 0.1), strength=1.0),
        materials={"ground": dict(kind="diffuse", base=(0.7, 0.7, 0.7)),
                   "green": dict(kind="principled", base=(0.2, 0.7, 0.2), roughness=0.5)},
        spheres=[((0.0, 0.0, -1000.0), 1000.0, "ground"), ((-2.0, 0.0, 0.7), 0.7, "green"),
                 ((2.0, 0.0, 0.7), 0.7, "green")],
        left_out=[dict(kind="cube", name="Cube", location=(0.0, 0.0, 0.5)),
                  dict(kind="torus", name="Torus", location=(0.0, 2.0, 0.5)),
                  dict(kind="ellipsoid", name="Ellipsoid", location=(0.0, -2.0, 0.5))],
        lights=[dict(type="POINT", name="Point", location=(2.0, -4.0, 5.0), energy=1000.0, radius=0.1)],
    ),
}


# ---- the sphereflake: 7,381 instances of one sphere mesh --------------------------------------------

FLAKE_LEVEL = 4
# The SPD sphereflake's material (tracer/sphereflake.py, as balls.c writes it: colour (1, 0.9, 0.7), Kd = Ks =
# 0.5, Phong shine 3.08, mirror Kr = Ks) as a Principled BSDF, as far as the add-on's mapping (docs/blender.md)
# allows; see FLAKE_MATERIAL_NOTE.
FLAKE_MATERIAL = dict(kind="principled", base=(1.0, 0.9, 0.7), roughness=0.3, specular=0.5)
FLAKE_MATERIAL_NOTE = (
    "Principled BSDF, base colour (1, 0.9, 0.7) and roughness 0.3, for the SPD's sphere material. The mapping "
    "gives a dielectric kd = 1 (the SPD's Kd = 0.5 would need metallic 0.5, which the mapping turns into a "
    "full-strength metal: further off), a Fresnel-weighted GGX highlight instead of the SPD's white Ks = 0.5 "
    "Phong lobe, and no mirror ray (roughness 0.3 > 0.2) where the SPD reflects half the light: in Cycles the "
    "same material reflects its neighbours blurred at F0 = 0.04, which the tracer leaves out.")


def sphereflake_spec(level: int = FLAKE_LEVEL) -> dict:
    """tracer.sphereflake(level) as a scene description: the spheres are instanced on points (geometry
    nodes), the lights, camera (45 degrees, square frame) and background are the tracer's."""
    from tracer.sphereflake import sphereflake
    scene, settings = sphereflake(level)
    eye = [float(v) for v in scene.camera.position]
    lens = 18.0 / math.tan(math.radians(scene.camera.fov_deg) / 2.0)   # 36 mm sensor, AUTO fit, square
    return dict(
        resolution=(settings.width, settings.height),
        camera=dict(position=tuple(eye), look_at=(0.0, 0.0, 0.0), lens=lens),
        world=dict(color=tuple(float(v) for v in scene.world.background), strength=1.0),
        materials={"flake": FLAKE_MATERIAL},
        spheres=[(tuple(float(v) for v in c), float(r), "flake")
                 for c, r in zip(scene.spheres.centers, scene.spheres.radii)],
        instance_spheres=dict(segments=128, rings=64),
        lights=[dict(type="POINT", name=f"Light {i}", location=tuple(float(v) for v in light.position),
                     energy=float(light.strength) * 4 * math.pi, radius=0.0)
                for i, light in enumerate(scene.lights)],
        whitted_gl=dict(samples=4, max_depth=settings.max_depth),
    )


try:
    SCENES["sphereflake"] = sphereflake_spec()
except ModuleNotFoundError as error:   # build.py copied alone (make test-blender): no tracer to import
    if error.name != "tracer":
        raise


# ---- building them in bpy ---------------------------------------------------------------------------

def _look_rotation(position, target):
    from mathutils import Vector
    return (Vector(target) - Vector(position)).to_track_quat("-Z", "Y").to_euler()


def node_material(name: str, shader_type: str):
    """A new material whose node tree is one `shader_type` node feeding the Material Output;
    returns the material, the shader node and the output node."""
    import bpy
    material = bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):
        material.use_nodes = True
    tree = material.node_tree
    for node in list(tree.nodes):
        tree.nodes.remove(node)
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    shader = tree.nodes.new(shader_type)
    tree.links.new(shader.outputs[0], output.inputs["Surface"])
    return material, shader, output


def make_material(name: str, spec: dict):
    if spec["kind"] == "diffuse":
        material, shader, _ = node_material(name, "ShaderNodeBsdfDiffuse")
        shader.inputs["Color"].default_value = (*spec["base"], 1.0)
        shader.inputs["Roughness"].default_value = 0.0
    else:
        material, shader, _ = node_material(name, "ShaderNodeBsdfPrincipled")
        inputs = shader.inputs
        inputs["Base Color"].default_value = (*spec["base"], 1.0)
        inputs["Metallic"].default_value = spec.get("metallic", 0.0)
        inputs["Roughness"].default_value = spec.get("roughness", 0.5)
        inputs["IOR"].default_value = spec.get("ior", 1.5)
        inputs["Transmission Weight"].default_value = spec.get("transmission", 0.0)
        inputs["Specular IOR Level"].default_value = spec.get("specular", 0.5)
        inputs["Emission Color"].default_value = (*spec.get("emission", (0.0, 0.0, 0.0)), 1.0)
        inputs["Emission Strength"].default_value = spec.get("emission_strength", 0.0)
    material.diffuse_color = (*spec["base"], 1.0)
    return material


def add_sphere(name, centre, radius, material, collection=None):
    import bpy
    segments, rings = (96, 48) if radius > 100 else (32, 16)
    mesh = bpy.data.meshes.new(name)
    import bmesh
    bm = bmesh.new()
    bmesh.ops.create_uvsphere(bm, u_segments=segments, v_segments=rings, radius=radius)
    bm.to_mesh(mesh)
    bm.free()
    for polygon in mesh.polygons:
        polygon.use_smooth = True
    mesh.materials.append(material)
    obj = bpy.data.objects.new(name, mesh)
    obj.location = centre
    (collection or bpy.context.scene.collection).objects.link(obj)
    return obj


def add_light(spec):
    import bpy
    from mathutils import Vector
    light = bpy.data.lights.new(spec["name"], spec["type"])
    light.color = spec.get("color", (1.0, 1.0, 1.0))
    obj = bpy.data.objects.new(spec["name"], light)
    if spec["type"] == "SUN":
        light.energy = spec["strength"]
        light.angle = spec.get("angle", 0.0)
        obj.rotation_euler = Vector(spec["direction"]).to_track_quat("-Z", "Y").to_euler()
        obj.location = (0.0, 0.0, 10.0)
    else:
        light.energy = spec["energy"]
        obj.location = spec["location"]
        if "look_at" in spec:
            obj.rotation_euler = _look_rotation(spec["location"], spec["look_at"])
        if spec["type"] in ("POINT", "SPOT"):
            light.shadow_soft_size = spec.get("radius", 0.0)
        if spec["type"] == "SPOT":
            light.spot_size = spec["spot_size"]
            light.spot_blend = spec["spot_blend"]
        if spec["type"] == "AREA":
            light.shape = spec["shape"]
            light.size = spec["size"]
            if "size_y" in spec:
                light.size_y = spec["size_y"]
    bpy.context.scene.collection.objects.link(obj)
    return obj


def setup_scene(spec):
    import bpy
    scene = bpy.context.scene
    scene.render.engine = "WHITTED_GL"
    scene.render.resolution_x, scene.render.resolution_y = spec["resolution"]
    scene.render.resolution_percentage = 100
    scene.render.filter_size = 1.5
    scene.whitted_gl.samples = 4
    camera = bpy.data.cameras.new("Camera")
    camera.lens = spec["camera"]["lens"]
    camera.sensor_fit = "AUTO"
    camera.sensor_width = 36.0
    camera.clip_end = 5000.0
    camera_object = bpy.data.objects.new("Camera", camera)
    camera_object.location = spec["camera"]["position"]
    camera_object.rotation_euler = _look_rotation(spec["camera"]["position"], spec["camera"]["look_at"])
    scene.collection.objects.link(camera_object)
    scene.camera = camera_object
    world = bpy.data.worlds.new("World")
    scene.world = world
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    world.color = spec["world"]["color"]
    tree = world.node_tree
    background = next(n for n in tree.nodes if n.bl_idname == "ShaderNodeBackground")
    background.inputs["Color"].default_value = (*spec["world"]["color"], 1.0)
    background.inputs["Strength"].default_value = spec["world"]["strength"]
    world.cycles_visibility.diffuse = False   # Whitted-like comparisons in Cycles: the world lights nothing


def add_geometry_nodes(spec, material):
    import bpy
    holder = bpy.data.objects.new("GN Spheres", bpy.data.meshes.new("GN Spheres"))
    bpy.context.scene.collection.objects.link(holder)
    tree = bpy.data.node_groups.new("Sphere Line", "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    nodes, links = tree.nodes, tree.links
    output = nodes.new("NodeGroupOutput")
    line = nodes.new("GeometryNodeMeshLine")
    line.inputs["Count"].default_value = spec["count"]
    line.inputs["Start Location"].default_value = spec["start"]
    line.inputs["Offset"].default_value = spec["offset"]
    ico = nodes.new("GeometryNodeMeshIcoSphere")
    ico.inputs["Radius"].default_value = spec["radius"]
    ico.inputs["Subdivisions"].default_value = 3
    set_material = nodes.new("GeometryNodeSetMaterial")
    set_material.inputs["Material"].default_value = material
    instance = nodes.new("GeometryNodeInstanceOnPoints")
    links.new(ico.outputs["Mesh"], set_material.inputs["Geometry"])
    links.new(line.outputs["Mesh"], instance.inputs["Points"])
    links.new(set_material.outputs["Geometry"], instance.inputs["Instance"])
    links.new(instance.outputs["Instances"], output.inputs["Geometry"])
    modifier = holder.modifiers.new("Spheres", "NODES")
    modifier.node_group = tree
    return holder


def add_instanced_spheres(spheres, materials, segments: int, rings: int):
    """Every sphere as an instance of one smooth UV sphere of radius 1 (geometry nodes: Instance on
    Points, scaled by a point attribute "radius"), one points object per material."""
    import bpy
    import numpy as np
    holders = []
    for material_name in dict.fromkeys(m for _, _, m in spheres):
        chosen = [(c, r) for c, r, m in spheres if m == material_name]
        mesh = bpy.data.meshes.new(f"Sphere points {material_name}")
        mesh.vertices.add(len(chosen))
        mesh.vertices.foreach_set("co", np.array([c for c, _ in chosen], dtype=np.float32).ravel())
        radius = mesh.attributes.new("radius", "FLOAT", "POINT")
        radius.data.foreach_set("value", np.array([r for _, r in chosen], dtype=np.float32))
        mesh.update()
        holder = bpy.data.objects.new(f"Spheres {material_name}", mesh)
        bpy.context.scene.collection.objects.link(holder)
        tree = bpy.data.node_groups.new(f"Sphere instances {material_name}", "GeometryNodeTree")
        tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
        tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
        nodes, links = tree.nodes, tree.links
        group_in, group_out = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")
        sphere = nodes.new("GeometryNodeMeshUVSphere")
        sphere.inputs["Segments"].default_value = segments
        sphere.inputs["Rings"].default_value = rings
        sphere.inputs["Radius"].default_value = 1.0
        smooth = nodes.new("GeometryNodeSetShadeSmooth")
        set_material = nodes.new("GeometryNodeSetMaterial")
        set_material.inputs["Material"].default_value = materials[material_name]
        attribute = nodes.new("GeometryNodeInputNamedAttribute")
        attribute.data_type = "FLOAT"
        attribute.inputs["Name"].default_value = "radius"
        instance = nodes.new("GeometryNodeInstanceOnPoints")
        links.new(sphere.outputs["Mesh"], smooth.inputs["Geometry"])
        links.new(smooth.outputs["Geometry"], set_material.inputs["Geometry"])
        links.new(group_in.outputs[0], instance.inputs["Points"])
        links.new(set_material.outputs["Geometry"], instance.inputs["Instance"])
        links.new(attribute.outputs["Attribute"], instance.inputs["Scale"])
        links.new(instance.outputs["Instances"], group_out.inputs[0])
        modifier = holder.modifiers.new("Spheres", "NODES")
        modifier.node_group = tree
        holders.append(holder)
    return holders


def add_left_out(spec):
    import bpy
    if spec["kind"] == "cube":
        bpy.ops.mesh.primitive_cube_add(size=1.0, location=spec["location"])
    elif spec["kind"] == "torus":
        bpy.ops.mesh.primitive_torus_add(location=spec["location"], major_radius=0.6, minor_radius=0.2)
    else:
        bpy.ops.mesh.primitive_uv_sphere_add(radius=0.5, location=spec["location"])
        bpy.context.object.scale = (1.5, 1.0, 0.6)
    bpy.context.object.name = spec["name"]
    bpy.context.object.data.materials.append(bpy.data.materials["ground"])


def build(spec: dict, path: Path) -> None:
    """The scene `spec` (one of SCENES, or sphereflake_spec(level)) built anew and saved as `path`."""
    import bpy
    bpy.ops.wm.read_homefile(use_empty=True)  # keeps the preferences: enabled add-ons stay
    setup_scene(spec)
    materials = {key: make_material(key, value) for key, value in spec["materials"].items()}
    if "instance_spheres" in spec:
        add_instanced_spheres(spec["spheres"], materials, **spec["instance_spheres"])
    else:
        for i, (centre, radius, material) in enumerate(spec["spheres"]):
            add_sphere(f"Sphere.{i:02d} {material}", centre, radius, materials[material])
    for light in spec["lights"]:
        add_light(light)
    for key, value in spec.get("whitted_gl", {}).items():
        setattr(bpy.context.scene.whitted_gl, key, value)
    if "collection" in spec:
        info = spec["collection"]
        collection = bpy.data.collections.new(info["name"])   # not linked to the scene: instanced only
        for i, (centre, radius, material) in enumerate(info["spheres"]):
            add_sphere(f"{info['name']}.{i}", centre, radius, materials[material], collection)
        for i, instancer in enumerate(info["instancers"]):
            empty = bpy.data.objects.new(f"{info['name']} instance {i}", None)
            empty.instance_type = "COLLECTION"
            empty.instance_collection = collection
            empty.location = instancer["location"]
            empty.rotation_euler = (0.0, 0.0, instancer["rotation_z"])
            empty.scale = (instancer["scale"],) * 3
            bpy.context.scene.collection.objects.link(empty)
    if "geometry_nodes" in spec:
        add_geometry_nodes(spec["geometry_nodes"], materials[spec["geometry_nodes"]["material"]])
    for item in spec.get("left_out", []):
        add_left_out(item)
    bpy.context.preferences.filepaths.save_version = 0   # no .blend1 backup beside a rebuilt scene
    bpy.ops.wm.save_as_mainfile(filepath=str(path), compress=True)
    print(f"wrote {path}")


def main(argv) -> None:
    import bpy
    names = argv or list(SCENES)
    registered_here = not hasattr(bpy.types.Scene, "whitted_gl")
    if registered_here:   # not installed as an extension: the checkout's
        import addon
        addon.register()
    try:
        for name in names:
            build(SCENES[name], HERE / f"{name}.blend")
    finally:
        if registered_here:   # bpy 4.2 crashes and 4.5 hangs at exit while classes are registered
            addon.unregister()


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else
         [] if "bpy" in sys.modules and sys.argv[0].endswith("blender") else sys.argv[1:])
