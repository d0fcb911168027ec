"""Blender settings a scene uses that the tracer does not model: each named in one warning, so that no
setting is silently ignored (issue 13). The export calls these once per render.

Light linking, motion blur and the render passes addon/passes.py does not render: Cycles honours all of
them; the tracer renders as if each had its default. (Ray visibility, holdout, Cast Shadow, the camera's clip range and
stereo views are modelled: addon/export/, addon/engine.py.)
"""

from __future__ import annotations

from .report import few_names

# Render passes a view layer can ask for that the tracer does not render, by the name the View Layer
# Properties show (addon/passes.py renders Z, Mist, Normal, Position and the Object and Material Index).
PASSES = {"use_pass_vector": "Vector", "use_pass_uv": "UV", "use_pass_shadow": "Shadow",
          "use_pass_ambient_occlusion": "AO", "use_pass_emit": "Emission", "use_pass_environment": "Environment", "use_pass_diffuse_direct": "Diffuse Direct",
          "use_pass_diffuse_color": "Diffuse Color", "use_pass_glossy_direct": "Glossy Direct",
          "use_pass_glossy_color": "Glossy Color", "use_pass_transmission_direct": "Transmission Direct",
          "use_pass_transmission_color": "Transmission Color", "use_pass_cryptomatte_object": "Cryptomatte Object",
          "use_pass_cryptomatte_material": "Cryptomatte Material"}


def _named(names: list[str]) -> str:
    return f"{len(names):,} ({few_names(names)})"


def light_linking(objects) -> list[str]:
    """A warning for the objects (evaluated) that use light linking."""
    linked = []
    for obj in objects:
        linking = getattr(obj, "light_linking", None)
        if linking is not None and (linking.receiver_collection is not None or linking.blocker_collection is not None):
            linked.append(obj.original.name if obj.original is not None else obj.name)
    if linked:
        return [f"light linking is not modelled; every light lights everything: {_named(linked)}"]
    return []


def render_features(render, view_layer) -> list[str]:
    """Warnings for motion blur and the passes not rendered."""
    warnings = []
    if render.use_motion_blur:
        warnings.append("motion blur is not modelled (Render Properties › Motion Blur): the frame is rendered "
                        "at the shutter's centre time")
    asked = [label for attribute, label in PASSES.items() if getattr(view_layer, attribute, False)]
    if asked:
        warnings.append(f"these passes are not rendered and stay empty: {', '.join(asked)}")
    return warnings
