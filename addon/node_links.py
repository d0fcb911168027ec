"""Shader-node links: what really feeds a socket, through reroutes, muted nodes and node groups (into a
group's tree and out through its Group Output; from a Group Input back out to the group node's input)."""

from __future__ import annotations


def group_output(tree):
    """A node group's active Group Output node (the first, where none is marked active), or None."""
    outputs = [node for node in tree.nodes if node.bl_idname == "NodeGroupOutput"]
    active = [node for node in outputs if getattr(node, "is_active_output", False)]
    return (active or outputs or [None])[0]


def by_identifier(sockets, identifier: str):
    """The socket of ``sockets`` with this identifier (a collection's keys are names), or None."""
    return next((socket for socket in sockets if socket.identifier == identifier), None)


def follow(socket, groups: tuple = ()):
    """What feeds input ``socket`` (inside the group nodes ``groups``, outermost first): ``(node, output,
    groups)`` for the node that computes it, or ``(None, socket, groups)`` with the unlinked (or muted-link)
    socket whose default value it takes. A group without a tree, or a Group Input outside any group, is
    returned as the node: the caller names it."""
    while socket.is_linked:
        link = socket.links[0]
        if not link.is_valid or getattr(link, "is_muted", False):
            break
        node, output = link.from_node, link.from_socket
        if node.bl_idname == "NodeReroute":
            socket = node.inputs[0]
        elif node.mute:
            passthrough = [l for l in node.internal_links if l.to_socket == output]
            if not passthrough:
                break   # a muted node without a pass-through gives its output's default
            socket = passthrough[0].from_socket
        elif node.bl_idname == "ShaderNodeGroup" and node.node_tree is not None \
                and group_output(node.node_tree) is not None:
            inner = by_identifier(group_output(node.node_tree).inputs, output.identifier)
            if inner is None:
                break
            socket, groups = inner, groups + (node,)
        elif node.bl_idname == "NodeGroupInput" and groups:
            outer = by_identifier(groups[-1].inputs, output.identifier)
            if outer is None:
                break
            socket, groups = outer, groups[:-1]
        else:
            return node, output, groups
    return None, socket, groups
