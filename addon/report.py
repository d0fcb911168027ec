"""Warnings as a user reads them: one line per kind, with a count and a few names."""

from __future__ import annotations

import ast
import re

NAMES_SHOWN = 3      # names in one warning line; its count says how many there are
# "light 'Lamp': text": a warning about one named thing, which other things of that kind can share.
NAMED_WARNING = re.compile(r"""(?P<kind>[a-z]+) (?P<name>'(?:[^'\\]|\\.)*'|"(?:[^"\\]|\\.)*"): (?P<text>.+)""",
                           re.S)


def counted(count: int, noun: str) -> str:
    """'1 sphere', '3,000 spheres'."""
    return f"{count:,} {noun}{'' if count == 1 else 's'}"


def few_names(names: list[str]) -> str:
    """'A, B, C, ...': the first NAMES_SHOWN of ``names``."""
    return ", ".join(names[:NAMES_SHOWN]) + (", ..." if len(names) > NAMES_SHOWN else "")


def one_line_per_kind(warnings: list[str]) -> list[str]:
    """``warnings`` each once, in order, and those that differ only in the thing they name ("light 'A': X",
    "light 'B': X") as one line with a count and a few names ("2 lights: X (A, B)")."""
    names_by_kind: dict[tuple, list[str]] = {}
    for warning in dict.fromkeys(warnings):
        named = NAMED_WARNING.fullmatch(warning)
        key = (named["kind"], named["text"]) if named else (None, warning)
        names_by_kind.setdefault(key, []).append(ast.literal_eval(named["name"]) if named else "")
    return [text if kind is None else f"{kind} {names[0]!r}: {text}" if len(names) == 1
            else f"{counted(len(names), kind)}: {text} ({few_names(names)})"
            for (kind, text), names in names_by_kind.items()]


def left_out_summary(left_out: dict[str, str]) -> str:
    """The left-out objects (name -> reason) grouped by reason, the most common first:
    '3,000 mesh, not a sphere (Cube, Cube.001, Cube.002, ...); 1 curve (Curve)'."""
    names_by_reason: dict[str, list[str]] = {}
    for name, reason in sorted(left_out.items()):
        names_by_reason.setdefault(reason, []).append(name)
    groups = sorted(names_by_reason.items(), key=lambda group: -len(group[1]))
    return "; ".join(f"{len(names):,} {reason} ({few_names(names)})" for reason, names in groups)


def left_out_message(left_out: dict[str, str]) -> str:
    return (f"left out {counted(len(left_out), 'object')} it cannot model (only spheres are rendered): "
            f"{left_out_summary(left_out)}")


class ReportedWarnings:
    """The warnings reported in the render under way. Blender makes a new engine for each frame of an
    animation, so the record outlives engines (renderers.reported_warnings): an animation reports each
    warning on the first frame that has it; a still render, or an animation started again from its first
    frame, reports afresh."""

    def __init__(self):
        self.last_animation_frame: tuple[str, int] | None = None    # (scene, frame)
        self.messages: set[str] = set()

    def start(self, scene, is_animation: bool) -> None:
        frame = scene.frame_current
        continuing = (is_animation and self.last_animation_frame is not None and frame != scene.frame_start
                      and self.last_animation_frame[0] == scene.name_full and self.last_animation_frame[1] < frame)
        if not continuing:
            self.messages = set()
        self.last_animation_frame = (scene.name_full, frame) if is_animation else None

    def is_new(self, message: str) -> bool:
        new = message not in self.messages
        self.messages.add(message)
        return new
