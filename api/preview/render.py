"""Render a replayed plan: one self-contained HTML file (inline script and style, no
network fetches, a small canvas 3-D renderer with orbit, play and a time slider). PNG
frames: :mod:`api.preview.png`."""

from __future__ import annotations

import json
from importlib import resources
from typing import Any

__all__ = ["render_html"]

_PLACEHOLDER = "/*__PLAN_DATA__*/"


def render_html(frames_json: dict[str, Any], *, title: str = "MODUR plan preview") -> str:
    """The preview page with ``frames_json`` (:meth:`PlanFrames.to_json`) embedded."""
    template = resources.files("api.preview").joinpath("template.html").read_text("utf-8")
    payload = json.dumps(frames_json, allow_nan=False, separators=(",", ":"))
    # inside <script> a "</" could end the element early; JSON allows "<\/" for it
    payload = payload.replace("</", "<\\/")
    page = template.replace(_PLACEHOLDER, payload, 1)
    return page.replace("<title>MODUR plan preview</title>", f"<title>{_escape(title)}</title>", 1)


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
