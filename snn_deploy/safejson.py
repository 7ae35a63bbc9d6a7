"""JSON of users' files (a deployment's manifest), parsed with bounds.

``json.loads`` recurses once per level of nesting (a manifest nested 100 000 deep is a
``RecursionError``) and turns a digit string of any length into an int (Python refuses one of
more than 4300 digits with a ``ValueError``; older 3.10 releases spend quadratic time on it).
Here a document nested deeper than :data:`MAX_DEPTH` levels, or holding an integer of more than
:data:`MAX_INT_DIGITS` digits, is a ``UserError`` naming the file. Syntax errors stay
``json.JSONDecodeError`` for the caller to word.
"""

from __future__ import annotations

import json
from typing import Any

from snn_deploy.errors import UserError
from snn_deploy.safeyaml import MAX_DEPTH

#: the most digits of an integer (a sha256 as a number has 78; no count of the project's has 20)
MAX_INT_DIGITS = 100


def loads(text: str, source: str) -> Any:
    """The document in ``text`` (as ``json.loads``), refused by name past the bounds."""

    def bounded_int(digits: str) -> int:
        if len(digits.lstrip("-")) > MAX_INT_DIGITS:
            raise UserError(
                f"{source}: a number of {len(digits.lstrip('-'))} digits (more than "
                f"{MAX_INT_DIGITS})"
            )
        return int(digits)

    try:
        doc = json.loads(text, parse_int=bounded_int)
    except RecursionError:
        raise UserError(
            f"{source}: JSON nested too deeply (more than {MAX_DEPTH} levels)"
        ) from None
    if _depth(doc) > MAX_DEPTH:
        raise UserError(f"{source}: JSON nested too deeply (more than {MAX_DEPTH} levels)")
    return doc


def _depth(doc: Any) -> int:
    """Levels of lists and objects in ``doc`` (0 for a scalar), without recursion."""
    deepest, todo = 0, [(doc, 1)]
    while todo:
        node, level = todo.pop()
        if isinstance(node, dict):
            node = list(node.values())
        if isinstance(node, list):
            deepest = max(deepest, level)
            todo.extend((v, level + 1) for v in node if isinstance(v, (dict, list)))
    return deepest
