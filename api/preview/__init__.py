"""Plan previews: a standalone offline HTML animation and PNG frames."""

from api.preview.png import frame_figure, write_png_frames
from api.preview.render import render_html

__all__ = ["frame_figure", "render_html", "write_png_frames"]
