"""Generated blocks inside hand-written Markdown files, between a begin and an end marker.

The README's results block and the model cards' training-budget blocks are written by commands
(`dynfm leaderboard build --readme`, `dynfm train card --readme`) so that numbers are copied by
code, never by hand; the text around a block stays the author's.
"""

from __future__ import annotations

from pathlib import Path

from dynfm.fileio import atomic_write_text


def replace_block(path: str | Path, begin: str, end: str, block: str) -> bool:
    """Replace the text between the marker lines of ``path`` (atomically); True if the file changed."""
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    if begin not in text or end not in text or text.index(begin) > text.index(end):
        raise ValueError(f"{path}: no generated block; add the two lines\n{begin}\n{end}\nwhere it goes")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    new = f"{head}{begin}\n{block.rstrip()}\n{end}{tail}"
    if new == text:
        return False
    atomic_write_text(path, new)
    return True
