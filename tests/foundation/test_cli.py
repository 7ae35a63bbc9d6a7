import subprocess
import sys

import pytest

from snn_deploy.cli.main import main


def test_help_lists_doctor_and_imports_no_torch():
    code = (
        "import sys\n"
        "from snn_deploy.cli.main import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "assert 'torch' not in sys.modules and 'lava' not in sys.modules, 'heavy'\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "doctor" in out.stdout


def test_unknown_command_exits_1(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["no-such-command"])
    assert exc.value.code == 1


@pytest.mark.lava
def test_lava_smoke_network_spikes():
    from snn_deploy.lava.smoke import run_conv_lif_smoke

    r = run_conv_lif_smoke(num_steps=8, size=6)
    assert r.num_steps == 8
    assert all(n > 0 for n in r.spikes_per_layer)


@pytest.mark.lava
def test_lava_runs_after_the_start_method_was_fixed():
    # a tqdm bar or joblib fixes multiprocessing's start method; Lava must still start afterwards
    code = (
        "import multiprocessing as mp\n"
        "mp.RLock()\n"  # what tqdm's first bar does
        "assert mp.get_start_method(allow_none=True) is not None\n"
        "from snn_deploy.lava.smoke import run_conv_lif_smoke\n"
        "r = run_conv_lif_smoke(num_steps=8, size=6)\n"
        "assert sum(r.spikes_per_layer) > 0\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
