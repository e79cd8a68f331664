"""The generated blocks of a scene file: the text between ``<!-- tag:begin ... -->`` and
``<!-- tag:end -->`` markers, which the texture scripts (``make_textures.py`` here and in
``gallery/``) rewrite from their layouts."""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path


def write_blocks(path: Path, blocks: Iterable[tuple[str, str]]) -> None:
    """Replace each (tag, block) between its markers in ``path``; each marker pair must be there
    exactly once."""
    text = path.read_text()
    for tag, block in blocks:
        pat = re.compile(rf"(<!-- {tag}:begin[^>]*-->\n).*?[ \t]*(<!-- {tag}:end -->)", re.S)
        text, n = pat.subn(lambda m, blk=block: m.group(1) + blk + "    " + m.group(2), text)
        assert n == 1, f"markers {tag}:begin / {tag}:end not found in {path}"
    path.write_text(text)
    print(path)
