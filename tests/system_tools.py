"""Tests that need Debian's packages (the AVR toolchain, Chromium).

``scripts/test`` installs them and sets ``MODUR_SYSTEM_TOOLS=required``: there (and
under ``CI``) a missing tool fails the test. A bare ``pytest`` elsewhere skips it,
naming what to install.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

__all__ = ["need_tool"]


def need_tool(tool: str, package: str) -> None:
    """Skip, or fail where the tools are required, when ``tool`` (a name on PATH or a
    path) is missing; ``package`` is what provides it."""
    if shutil.which(tool) is not None or Path(tool).exists():
        return
    message = f"{tool} is not installed ({package}; scripts/bootstrap --system installs it)"
    if os.environ.get("MODUR_SYSTEM_TOOLS") == "required" or os.environ.get("CI"):
        pytest.fail(message)
    pytest.skip(message)
