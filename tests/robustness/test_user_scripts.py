"""``scripts/reproduce_table_vii.py`` is a user command: bad input is one ``error:`` line (exit 1,
nothing written), a full stdout is named, and SIGINT / SIGTERM stop it like a CLI command
(exit 128 + signal, no traceback, its temporary directory removed): the CLI's machinery
(``cli.main.run_command``), not its own."""

from __future__ import annotations

import importlib.util
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from robustness.test_bad_inputs import _tree
from robustness.test_interrupts import _env, _reaped, _wait_for

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "reproduce_table_vii.py"


def _script():
    spec = importlib.util.spec_from_file_location("reproduce_table_vii", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _priced(inputs) -> list[str]:
    return ["--deploy", str(inputs["deploy"]), "--data", str(inputs["data"]), "--frames", "1"]


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--plot", "{deploy}/table.png"], "the --plot lies inside the input"),
        (["--plot", "{tmp}/table.txt"], "--plot must end in one of .png"),
        (["--deploy", "{tmp}/none"], "none: not a deployment directory"),
        (["--frames", "0"], "'--frames': 0 is not in the range"),
    ],
)
def test_bad_input_is_one_error_line_and_writes_nothing(inputs, tmp_path, capsys, argv, says):
    paths = {"deploy": inputs["deploy"], "tmp": tmp_path}
    argv = _priced(inputs) + [a.format(**paths) for a in argv]
    before = _tree(tmp_path), _tree(inputs["deploy"])
    with pytest.raises(SystemExit) as exc:
        _script().main(argv)
    err = capsys.readouterr().err
    errors = [ln for ln in err.splitlines() if ln.startswith("error: ")]
    assert exc.value.code == 1, err[-2000:]
    assert len(errors) == 1 and says in errors[0], err[-2000:]
    assert "Traceback" not in err
    assert (_tree(tmp_path), _tree(inputs["deploy"])) == before


def _start(inputs, tmp_path, stdout=subprocess.DEVNULL):
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir(exist_ok=True)
    cmd = [sys.executable, str(SCRIPT), *_priced(inputs)]
    return tmpdir, subprocess.Popen(cmd, env=_env(tmpdir), stdout=stdout,
                                    stderr=subprocess.PIPE, text=True)  # fmt: skip


def test_a_full_stdout_is_named(inputs, tmp_path):
    with open("/dev/full", "w") as full:
        _, proc = _start(inputs, tmp_path, stdout=full)
        with _reaped(proc):
            _, err = proc.communicate(timeout=300)
    assert proc.returncode == 1, err[-2000:]
    assert err.splitlines()[-1] == "error: no space left on the device"
    assert "Traceback" not in err


@pytest.mark.slow
@pytest.mark.parametrize(
    ("sig", "says"), [(signal.SIGTERM, "interrupted by SIGTERM"), (signal.SIGINT, "aborted")]
)
def test_a_signal_stops_it_like_a_command(inputs, tmp_path, sig, says):
    tmpdir, proc = _start(inputs, tmp_path)
    with _reaped(proc):
        started = _wait_for(lambda: any(tmpdir.glob("table-vii-*")) or proc.poll() is not None, 180)
        assert started and proc.poll() is None, "finished before it could be interrupted"
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, err[-2000:]
    assert err.splitlines()[-1] == says
    assert "Traceback" not in err
    assert _wait_for(lambda: not list(tmpdir.iterdir()), 5), list(tmpdir.iterdir())
