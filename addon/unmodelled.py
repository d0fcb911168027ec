"""Blender settings a scene uses that the tracer does not model: each named in one warning, so that no
setting is silently ignored (issue 13). The export calls :func:`unmodelled_settings` once per render.

Per-object ray visibility and holdout, a light's Cast Shadow, light linking, motion blur, render passes
besides Combined, stereo views, and a camera clip range that cuts a sphere: Cycles honours all of them;
the tracer renders as if each had its default.
"""

from __future__ import annotations

import numpy as np

from .report import few_names

# Object ray visibility switches, as the Object Properties › Visibility panel names them.
RAY_VISIBILITY = {"visible_camera": "camera", "visible_shadow": "shadow", "visible_glossy": "glossy",
                  "visible_transmission": "transmission"}
# Render passes a view layer can ask for, by the name the View Layer Properties show.
PASSES = {"use_pass_z": "Z", "use_pass_mist": "Mist", "use_pass_normal": "Normal", "use_pass_position": "Position",
          "use_pass_vector": "Vector", "use_pass_uv": "UV", "use_pass_object_index": "Object Index",
          "use_pass_material_index": "Material Index", "use_pass_shadow": "Shadow",
          "use_pass_ambient_occlusion": "AO", "use_pass_emit": "Emission", "use_pass_environment": "Environment",
          "use_pass_diffuse_direct": "Diffuse Direct", "use_pass_diffuse_color": "Diffuse Color",
          "use_pass_glossy_direct": "Glossy Direct", "use_pass_glossy_color": "Glossy Color",
          "use_pass_transmission_direct": "Transmission Direct",
          "use_pass_transmission_color": "Transmission Color", "use_pass_cryptomatte_object": "Cryptomatte Object",
          "use_pass_cryptomatte_material": "Cryptomatte Material"}
SPHERE_TYPES = {"MESH", "META", "POINTCLOUD"}   # what can become a sphere (a light's visibility is its own)


def _named(names: list[str]) -> str:
    return f"{len(names):,} ({few_names(names)})"


def object_flags(objects) -> list[str]:
    """Warnings for the objects' (evaluated, seen as themselves) ray visibility, holdout, light linking
    and the lights' Cast Shadow."""
    hidden: dict[str, list[str]] = {}
    holdout, linked, no_shadow = [], [], []
    for obj in objects:
        name = obj.original.name if obj.original is not None else obj.name
        if obj.type in SPHERE_TYPES:
            for attribute, ray in RAY_VISIBILITY.items():
                if not getattr(obj, attribute, True):
                    hidden.setdefault(ray, []).append(name)
            if getattr(obj, "is_holdout", False):
                holdout.append(name)
        linking = getattr(obj, "light_linking", None)
        if linking is not None and (linking.receiver_collection is not None or linking.blocker_collection is not None):
            linked.append(name)
        if obj.type == "LIGHT" and not getattr(obj.data, "use_shadow", True):
            no_shadow.append(name)
    warnings = [f"ray visibility: objects hidden from {ray} rays are rendered as visible: {_named(names)}"
                for ray, names in hidden.items()]
    if holdout:
        warnings.append(f"holdout is not modelled; rendered as ordinary objects: {_named(holdout)}")
    if linked:
        warnings.append(f"light linking is not modelled; every light lights everything: {_named(linked)}")
    if no_shadow:
        warnings.append(f"lights with Cast Shadow off still cast shadows: {_named(no_shadow)}")
    return warnings


def render_features(render, view_layer) -> list[str]:
    """Warnings for motion blur, passes besides Combined and stereo views."""
    warnings = []
    if render.use_motion_blur:
        warnings.append("motion blur is not modelled (Render Properties › Motion Blur): the frame is rendered "
                        "at the shutter's centre time")
    asked = [label for attribute, label in PASSES.items() if getattr(view_layer, attribute, False)]
    if asked:
        warnings.append(f"only the Combined pass is rendered; these passes stay empty: {', '.join(asked)}")
    if render.use_multiview:
        warnings.append("stereoscopy / multiview is not modelled: every view gets the scene camera's image")
    return warnings


def clipped_spheres(camera_data, camera, width: int, height: int, spheres) -> list[str]:
    """A warning when the camera's clip range (``camera_data``, Blender's) cuts a sphere that the tracer's
    ``camera`` sees whole. A perspective camera sees no point of a sphere farther than its tangent length
    sqrt(d² - r²), and its near clip rectangle lies within clip start × sqrt(1 + hx² + hy²) of the eye."""
    if camera_data is None or len(spheres) == 0:
        return []
    offset = spheres.centers - camera.position
    distance, radii = np.linalg.norm(offset, axis=1), spheres.radii
    depth = offset @ camera.basis()[2]
    start, end = camera_data.clip_start, camera_data.clip_end
    if camera.projection == "perspective":
        hx, hy = camera.half_extent(width, height)
        outside = distance > radii
        near = outside & (depth + radii > 0.0) & (distance - radii < start * np.sqrt(1.0 + hx * hx + hy * hy))
        far = outside & (np.sqrt(np.maximum(distance ** 2 - radii ** 2, 0.0)) > end)
    else:
        near, far = (depth - radii < start) & (depth + radii > 0.0), depth + radii > end
    count = int((near | far).sum())
    if not count:
        return []
    return [f"camera clip start/end ({start:g} m / {end:g} m) are not modelled: {count} sphere(s) reach nearer "
            "than clip start or beyond clip end and are rendered whole"]
