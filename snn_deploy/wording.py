"""How counts and tables read in what users see: one plural rule and one column layout.

No numpy and no other stage, so the CLI's command modules may import it at their top.
"""

from __future__ import annotations

from collections.abc import Sequence


def plural(count: int, noun: str, plural_noun: str | None = None) -> str:
    """``count`` and the noun in its number: ``1 frame``, ``0 frames``, ``2 chips``.

    ``plural_noun`` where adding "s" is wrong (``plural(n, "box", "boxes")``); only the last
    word of ``noun`` takes the "s" (``plural(2, "timed run")`` is ``2 timed runs``)."""
    if count == 1:
        return f"{count} {noun}"
    return f"{count} {plural_noun if plural_noun is not None else noun + 's'}"


def columns(rows: Sequence[Sequence[str]], align: str, gap: int = 2) -> list[str]:
    """``rows`` (the header first) as lines of columns as wide as their widest cell, so that a
    value that widens moves the whole column; ``align`` has one ``<`` (left) or ``>`` (right)
    per column."""
    if any(len(r) != len(align) for r in rows):
        raise ValueError(f"every row needs {len(align)} cells for the alignment {align!r}")
    widths = [max(len(r[i]) for r in rows) for i in range(len(align))]
    sep = " " * gap
    return [
        sep.join(f"{cell:{a}{w}}" for cell, a, w in zip(r, align, widths, strict=True)).rstrip()
        for r in rows
    ]
