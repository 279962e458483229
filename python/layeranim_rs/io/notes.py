"""The warning category readers use to report data they dropped or could not resolve."""

from __future__ import annotations


class FormatWarning(UserWarning):
    """A file was read, but something in it was dropped or could not be resolved
    (per-face normals, a missing material library, …). The message names the file."""
