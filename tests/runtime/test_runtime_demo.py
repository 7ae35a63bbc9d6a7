"""``demo``'s output directory: it replaces its own previous output, never someone else's."""

from __future__ import annotations

import pytest

from snn_deploy.app.demo import MARKER, _claim_out_dir
from snn_deploy.errors import UserError


def test_a_previous_demo_output_is_replaced(tmp_path):
    out = tmp_path / "demo-out"
    _claim_out_dir(out, force=False)
    (out / "old.png").write_bytes(b"x")
    _claim_out_dir(out, force=False)
    assert sorted(p.name for p in out.iterdir()) == [MARKER]


def test_a_foreign_directory_needs_force(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("keep me")
    with pytest.raises(UserError, match="--force"):
        _claim_out_dir(out, force=False)
    assert (out / "thesis.tex").exists()
    _claim_out_dir(out, force=True)
    assert not (out / "thesis.tex").exists() and (out / MARKER).exists()


def test_demo_command_is_listed():
    from click.testing import CliRunner

    from snn_deploy.cli.main import cli

    result = CliRunner().invoke(cli, ["demo", "--help"])
    assert result.exit_code == 0 and "--force" in result.output
