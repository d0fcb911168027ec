"""Shader-node links: what really feeds a socket (through reroutes and muted nodes), and the colour
sockets fed per sphere: by an Attribute node (a point's or an instance's attribute, by name) or by
Object Info's Color (the object's colour, Object Properties > Viewport Display > Color)."""

from __future__ import annotations

from dataclasses import dataclass

# The Attribute node's types read per sphere: a point cloud's point attribute (Geometry) and an instance's
# (Instancer, which Cycles reads from the object itself where nothing instances it).
PER_SPHERE_ATTRIBUTE_TYPES = ("GEOMETRY", "INSTANCER")


def follow(socket, seen=None):
    """The node (and its output socket) that really feeds ``socket``, through reroutes and muted nodes."""
    seen = seen if seen is not None else set()
    while socket is not None and socket.is_linked:
        link = socket.links[0]
        if not link.is_valid or getattr(link, "is_muted", False):
            return None, None
        node = link.from_node
        if node.as_pointer() in seen:
            return None, None
        seen.add(node.as_pointer())
        if node.bl_idname == "NodeReroute":
            socket = node.inputs[0]
            continue
        if node.mute:
            passthrough = [l for l in node.internal_links if l.to_socket == link.from_socket]
            if not passthrough:
                return None, None
            socket = passthrough[0].from_socket
            continue
        return node, link.from_socket
    return None, None


@dataclass(frozen=True)
class ColorSource:
    """Where each sphere's base colour comes from: an attribute (its name and the Attribute node's type)
    or, with ``attribute`` empty, the object's colour."""
    attribute: str = ""
    attribute_type: str = ""

    def describe(self) -> str:
        return f"attribute {self.attribute!r}" if self.attribute else "Object Info's Color"


def color_source(socket) -> ColorSource | None:
    """The per-sphere source feeding colour ``socket``, or None (unlinked, or fed by anything else:
    Object Info's Random, an Attribute node's Fac or Alpha, or an Object or View Layer attribute)."""
    node, output = follow(socket)
    if node is None:
        return None
    if node.bl_idname == "ShaderNodeObjectInfo" and output.identifier == "Color":
        return ColorSource()
    if (node.bl_idname == "ShaderNodeAttribute" and output.identifier in ("Color", "Vector")
            and node.attribute_type in PER_SPHERE_ATTRIBUTE_TYPES and node.attribute_name):
        return ColorSource(node.attribute_name, node.attribute_type)
    return None
