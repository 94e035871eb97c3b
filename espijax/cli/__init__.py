"""The command line, one module per verb (``evaluate``, ``optimize``, ``sweep``, ``testbed``,
``reproduce``), option parsing (`_options`), all formatting and file writing (`_render`)."""

from ._main import build_parser, entry, main

__all__ = ["build_parser", "entry", "main"]
