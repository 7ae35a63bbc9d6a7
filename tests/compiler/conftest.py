"""Fixtures of the compiler tests: a tiny SpikeCloudNet (N = 5, 8 channels, 16 x 12 grid, T = 6)
with trained-looking BatchNorm statistics, saved as a real checkpoint."""

from __future__ import annotations

import pytest
from compiler_fixtures import TINY_RECIPE, make_tiny_model

from snn_deploy.errors import UserError
from snn_deploy.lava_env import prepare_lava

# Lava's message infrastructure calls multiprocessing.set_start_method("fork") when first
# imported, which fails once anything (a tqdm bar's lock) has fixed the start method: import it
# before any test draws a progress bar (where Lava is installed; tests that need it are marked).
try:
    prepare_lava()
except UserError:
    pass


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory):
    from snn_deploy.models.checkpoint import save_checkpoint

    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    save_checkpoint(path, make_tiny_model(), TINY_RECIPE, metrics={"ap": 0.0})
    return path


@pytest.fixture(scope="session")
def tiny_deploy(tiny_checkpoint, tmp_path_factory):
    """A DEPLOY directory compiled from the tiny checkpoint (with NIR)."""
    from snn_deploy.compiler.pipeline import CompileOptions, compile_checkpoint

    out = tmp_path_factory.mktemp("deploy") / "d"
    compile_checkpoint(str(tiny_checkpoint), out, CompileOptions(emit_nir=True, progress=False))
    return out
