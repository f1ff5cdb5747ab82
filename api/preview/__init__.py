"""Plan previews: a standalone offline HTML animation and PNG frames."""

from api.preview.render import render_html, write_png_frames

__all__ = ["render_html", "write_png_frames"]
