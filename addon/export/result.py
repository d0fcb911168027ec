"""What an export gives: the tracer's scene, the settings to render it with, and what the user is told."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..report import left_out_message, left_out_summary, one_line_per_kind
from ..tracer_link import tracer


@dataclass
class Export:
    """The scene the tracer models of a depsgraph. A viewport's export has no camera and no settings
    (its view gives them at each redraw); F12's has both."""
    scene: "tracer.Scene"
    settings: "tracer.RenderSettings | None" = None
    found: list[str] = field(default_factory=list)      # the warnings as found, a kind maybe many times
    left_out_reasons: dict[str, str] = field(default_factory=dict)   # object name -> why it is left out
    unmodelled: list[str] = field(default_factory=list)  # scene-wide features not modelled (unmodelled.py)

    @property
    def warnings(self) -> list[str]:
        """What the user is told, one line per kind: the left-out objects first, the unmodelled features last."""
        left_out = [left_out_message(self.left_out_reasons)] if self.left_out_reasons else []
        return left_out + one_line_per_kind(self.found) + self.unmodelled

    @property
    def left_out(self) -> list[str]:
        """'Name (reason)' for each object left out."""
        return [f"{name} ({reason})" for name, reason in sorted(self.left_out_reasons.items())]

    @property
    def left_out_summary(self) -> str:
        """The left-out objects grouped by reason, a few names each."""
        return left_out_summary(self.left_out_reasons)
