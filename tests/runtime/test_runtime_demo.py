"""``demo``'s output directory: it replaces its own previous output, never someone else's."""

from __future__ import annotations

import pytest

from snn_deploy.app.demo import MARKER, _claim_out_dir
from snn_deploy.errors import UserError


def test_a_previous_demo_output_is_replaced(tmp_path):
    out = tmp_path / "demo-out"
    _claim_out_dir(out, force=False).close()
    (out / "old.png").write_bytes(b"x")
    _claim_out_dir(out, force=False).close()
    assert sorted(p.name for p in out.iterdir()) == [MARKER]


def test_a_foreign_directory_is_never_replaced(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("keep me")
    for force in (False, True):
        with pytest.raises(UserError, match="left alone even with --force"):
            _claim_out_dir(out, force=force)
    assert sorted(p.name for p in out.iterdir()) == ["thesis.tex"]


def test_demo_command_is_listed():
    from click.testing import CliRunner

    from snn_deploy.cli.main import cli

    result = CliRunner().invoke(cli, ["demo", "--help"])
    assert result.exit_code == 0 and "--force" in result.output
