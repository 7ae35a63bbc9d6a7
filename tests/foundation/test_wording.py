"""One plural rule and one column layout for what users read."""

from __future__ import annotations

import pytest

from snn_deploy.wording import columns, plural


def test_plural_says_one_in_the_singular_and_every_other_count_in_the_plural():
    assert plural(1, "frame") == "1 frame"
    assert plural(0, "frame") == "0 frames"
    assert plural(2, "timed run") == "2 timed runs"
    assert plural(1, "box", "boxes") == "1 box"
    assert plural(3, "box", "boxes") == "3 boxes"


def test_columns_are_as_wide_as_their_widest_cell():
    lines = columns([["a", "n"], ["long name", "7"], ["b", "12345"]], "<>")
    assert lines == ["a              n", "long name      7", "b          12345"]
    with pytest.raises(ValueError, match="3 cells"):
        columns([["a", "b"]], "<<<")
