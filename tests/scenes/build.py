"""Writes the tracer's test scenes (tests/scenes/*.json) except whitted.json, which is written by hand.
Run from the repository root: python tests/scenes/build.py"""

import json
from pathlib import Path

HERE = Path(__file__).parent
GROUND = {"name": "ground", "color": [0.7, 0.7, 0.7], "kd": 1.0}
DIFFUSE = {"name": "diffuse", "color": [0.8, 0.3, 0.2], "kd": 1.0, "ks": 0.3, "roughness": 0.4, "shininess": 40}
CAMERA = {"position": [0.0, -6.0, 2.5], "look_at": [0.0, 0.0, 0.8], "fov_deg": 45}
SMALL = {"width": 160, "height": 120, "spp": 4, "shadow_samples": 4}


def on_ground(lights, materials=(GROUND, DIFFUSE), spheres=None, camera=CAMERA, world=None, render=SMALL):
    spheres = spheres or [{"center": [0.0, 0.0, -1000.0], "radius": 1000.0, "material": "ground"},
                          {"center": [0.0, 0.0, 1.0], "radius": 1.0, "material": "diffuse"}]
    return {"camera": camera, "materials": list(materials), "spheres": spheres, "lights": lights,
            "world": world or {"background": [0.05, 0.05, 0.08]}, "render": render}


SCENES = {
    "light_point": on_ground([{"type": "point", "position": [2.0, -2.0, 4.0], "strength": 40.0}]),
    "light_point_soft": on_ground([{"type": "point", "position": [2.0, -2.0, 4.0], "strength": 40.0,
                                    "radius": 0.6}]),
    "light_spot": on_ground([{"type": "spot", "position": [1.5, -1.5, 4.0], "direction": [-0.3, 0.3, -1.0],
                              "strength": 80.0, "radius": 0.2, "spot_angle_deg": 50.0, "blend": 0.3}]),
    "light_sun": on_ground([{"type": "sun", "direction": [-0.4, 0.5, -1.0], "strength": 3.0,
                             "angle_deg": 6.0, "color": [1.0, 0.95, 0.85]}]),
    "light_area_rectangle": on_ground([{"type": "area", "position": [1.0, -1.0, 3.5],
                                        "direction": [-0.2, 0.2, -1.0], "axis_u": [1.0, 0.0, 0.0],
                                        "size": [2.0, 1.0], "shape": "rectangle", "strength": 8.0}]),
    "light_area_disk": on_ground([{"type": "area", "position": [-1.0, -1.0, 3.0],
                                   "direction": [0.3, 0.3, -1.0], "axis_u": [1.0, 0.0, 0.0],
                                   "size": [1.5, 0.8], "shape": "disk", "strength": 12.0}]),
    "metal": on_ground(
        [{"type": "point", "position": [3.0, -4.0, 5.0], "strength": 60.0},
         {"type": "sun", "direction": [0.3, 0.6, -1.0], "strength": 1.0}],
        materials=[GROUND,
                   {"name": "gold", "color": [1.0, 0.78, 0.34], "kd": 0.0, "ks": 1.0, "kr": 1.0,
                    "specular_color": [1.0, 0.78, 0.34], "roughness": 0.1, "shininess": 200, "fresnel": "conductor"},
                   {"name": "copper", "color": [0.95, 0.64, 0.54], "kd": 0.0, "ks": 1.0, "kr": 1.0,
                    "specular_color": [0.95, 0.64, 0.54], "roughness": 0.3, "shininess": 60, "fresnel": "conductor"},
                   {"name": "chrome", "color": [0.55, 0.55, 0.55], "kd": 0.0, "ks": 1.0, "kr": 1.0,
                    "specular_color": [0.55, 0.56, 0.55], "roughness": 0.02, "shininess": 800, "fresnel": "conductor"}],
        spheres=[{"center": [0.0, 0.0, -1000.0], "radius": 1000.0, "material": "ground"},
                 {"center": [-2.1, 0.0, 0.9], "radius": 0.9, "material": "gold"},
                 {"center": [0.0, 0.5, 0.9], "radius": 0.9, "material": "copper"},
                 {"center": [2.1, 0.0, 0.9], "radius": 0.9, "material": "chrome"}],
        world={"background": [0.3, 0.4, 0.6]}),
    # Inside a dense sphere, rays leaving at more than asin(1/2.4) = 24.6 degrees reflect totally.
    "glass_tir": on_ground(
        [{"type": "point", "position": [2.0, -3.0, 5.0], "strength": 60.0}],
        materials=[GROUND,
                   {"name": "diamond", "color": [1.0, 1.0, 1.0], "kd": 0.0, "ks": 1.0, "kr": 1.0, "kt": 1.0,
                    "ior": 2.4, "roughness": 0.05, "shininess": 500},
                   {"name": "glass", "color": [0.9, 1.0, 0.95], "kd": 0.0, "ks": 1.0, "kr": 1.0, "kt": 1.0,
                    "ior": 1.5, "roughness": 0.05, "shininess": 500},
                   {"name": "red", "color": [0.8, 0.1, 0.1], "kd": 1.0},
                   {"name": "green", "color": [0.1, 0.7, 0.2], "kd": 1.0}],
        spheres=[{"center": [0.0, 0.0, -1000.0], "radius": 1000.0, "material": "ground"},
                 {"center": [-1.1, 0.0, 1.0], "radius": 1.0, "material": "diamond"},
                 {"center": [1.1, 0.0, 1.0], "radius": 1.0, "material": "glass"},
                 {"center": [-1.5, 3.0, 0.7], "radius": 0.7, "material": "red"},
                 {"center": [1.5, 3.0, 0.7], "radius": 0.7, "material": "green"}],
        world={"background": [0.6, 0.7, 0.9]}, render={**SMALL, "max_depth": 8}),
    "camera_inside_glass": on_ground(
        [{"type": "point", "position": [1.0, -1.0, 6.0], "strength": 80.0}],
        materials=[GROUND, DIFFUSE,
                   {"name": "glass", "color": [1.0, 1.0, 1.0], "kd": 0.0, "ks": 1.0, "kr": 1.0, "kt": 1.0,
                    "ior": 1.33, "roughness": 0.05, "shininess": 500}],
        spheres=[{"center": [0.0, 0.0, -1000.0], "radius": 1000.0, "material": "ground"},
                 {"center": [0.0, 0.0, 1.0], "radius": 1.0, "material": "diffuse"},
                 {"center": [0.8, -6.0, 2.5], "radius": 1.5, "material": "glass"}],
        world={"background": [0.3, 0.4, 0.6]}, render={**SMALL, "max_depth": 6}),
    # A unit sphere touching a ground sphere of radius 10 000 at the origin: contact shadow, no leaks.
    "ground_contact": on_ground(
        [{"type": "point", "position": [3.0, -1.0, 3.0], "strength": 40.0}],
        spheres=[{"center": [0.0, 0.0, -10000.0], "radius": 10000.0, "material": "ground"},
                 {"center": [0.0, 0.0, 1.0], "radius": 1.0, "material": "diffuse"}],
        camera={"position": [0.0, -5.0, 0.6], "look_at": [0.0, 0.0, 0.3], "fov_deg": 40}),
    "area_light": on_ground(
        [{"type": "area", "position": [0.0, -0.5, 4.0], "direction": [0.0, 0.0, -1.0], "axis_u": [1.0, 0.0, 0.0],
          "size": [3.0, 1.5], "shape": "rectangle", "strength": 6.0}],
        materials=[GROUND, DIFFUSE, {"name": "blue", "color": [0.15, 0.25, 0.8], "kd": 1.0},
                   {"name": "mirror", "color": [0.9, 0.9, 0.9], "kd": 0.0, "ks": 1.0, "kr": 1.0,
                    "fresnel": "none", "roughness": 0.05, "shininess": 300}],
        spheres=[{"center": [0.0, 0.0, -1000.0], "radius": 1000.0, "material": "ground"},
                 {"center": [-1.6, 0.3, 0.8], "radius": 0.8, "material": "diffuse"},
                 {"center": [0.2, 0.8, 0.6], "radius": 0.6, "material": "blue"},
                 {"center": [1.8, 0.0, 0.9], "radius": 0.9, "material": "mirror"}],
        render={**SMALL, "shadow_samples": 8}),
    "orthographic": {
        "camera": {**CAMERA, "projection": "orthographic", "ortho_scale": 6.0, "shift": [0.05, -0.02]},
        "materials": [GROUND, DIFFUSE], "lights": [{"type": "sun", "direction": [-0.3, 0.4, -1.0], "strength": 2.0}],
        "spheres": [{"center": [0.0, 0.0, -1000.0], "radius": 1000.0, "material": "ground"},
                    {"center": [0.0, 0.0, 1.0], "radius": 1.0, "material": "diffuse"}],
        "world": {"background": [0.3, 0.3, 0.3], "ambient": [0.2, 0.2, 0.25]}, "render": SMALL},
    "depth_of_field": on_ground(
        [{"type": "point", "position": [2.0, -3.0, 4.0], "strength": 50.0}],
        materials=[GROUND, DIFFUSE, {"name": "lamp", "color": [1, 1, 1], "kd": 0.2, "emission": [4.0, 3.0, 1.0]}],
        spheres=[{"center": [0.0, 0.0, -1000.0], "radius": 1000.0, "material": "ground"},
                 {"center": [0.0, 0.0, 1.0], "radius": 1.0, "material": "diffuse"},
                 {"center": [1.5, -2.5, 0.4], "radius": 0.4, "material": "lamp"},
                 {"center": [-2.0, 3.0, 1.0], "radius": 1.0, "material": "diffuse"}],
        camera={**CAMERA, "aperture_radius": 0.15, "focus_distance": 6.5}, render={**SMALL, "spp": 8}),
}

if __name__ == "__main__":
    for name, scene in SCENES.items():
        (HERE / f"{name}.json").write_text(json.dumps(scene, indent=1) + "\n")
        print(f"wrote {name}.json")
