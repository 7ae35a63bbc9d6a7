"""Validation of options shared by several commands (imports only click at module level)."""

from __future__ import annotations

import math
import re

import click

from snn_deploy.errors import UserError
from snn_deploy.wording import plural

_DEVICE = re.compile(r"^(cpu|cuda)(:\d+)?$")


def check_device(device: str, option: str = "--device") -> str:
    """``cpu``, ``cuda`` or ``cuda:N``, and for CUDA a visible device: else one UserError."""
    if not _DEVICE.match(device or ""):
        raise UserError(f"{option} {device!r}: use cpu, cuda or cuda:N")
    if device.startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise UserError(f"{option} {device}: no CUDA device is available on this machine")
        index = int(device.split(":")[1]) if ":" in device else 0
        count = torch.cuda.device_count()
        if index >= count:
            raise UserError(f"{option} {device}: this machine has {plural(count, 'CUDA device')}")
    return device


def given(ctx: click.Context, name: str) -> bool:
    """Whether the user gave option ``name`` (not its default)."""
    source = ctx.get_parameter_source(name)
    return source is not None and source != click.core.ParameterSource.DEFAULT


def refuse_options(given_options: dict[str, bool], why: str) -> None:
    """One UserError naming every option given that this run does not use: an option is
    honoured or refused, never silently ignored."""
    names = [name for name, was_given in given_options.items() if was_given]
    if names:
        verb = "is" if len(names) == 1 else "are"
        raise UserError(f"{', '.join(names)} {verb} {why}")


# ---- numeric options: finite and within a range that --help states ----------------------------
class FiniteFloat(click.FloatRange):
    """A float option in a range (click prints it in ``--help``); NaN, which every comparison
    lets through, and infinities are refused like any value outside the range."""

    name = "float"

    def convert(self, value, param, ctx):
        rv = super().convert(value, param, ctx)
        if not math.isfinite(rv):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return rv


def number(lo: float | None = None, hi: float | None = None, lo_open: bool = False,
           hi_open: bool = False) -> FiniteFloat:  # fmt: skip
    """A float option's type: finite, in ``[lo, hi]`` (``lo_open``/``hi_open``: open ends)."""
    return FiniteFloat(lo, hi, min_open=lo_open, max_open=hi_open)


def integer(lo: int, hi: int) -> click.IntRange:
    """The type of an integer option: in ``[lo, hi]`` (both bounds given, so no option takes an
    integer that no run could use; click prints the range in ``--help``)."""
    return click.IntRange(lo, hi)


# The ranges several commands share. Frame ids have 6 digits (KITTI's NNNNNN); seeds stay below
# 2^31 so that ``seed + run`` is a valid numpy / scikit-learn seed.
FRAMES = integer(1, 999_999)
SEED = integer(0, 2**31 - 1)
EPOCHS = integer(1, 100_000)
MESSAGE_BITS = integer(0, 24)  # Lava's graded spikes: at most 24 bits
STEPS = integer(1, 10**9)  # time steps of a netx run; the emulator refuses what will not fit
RESET_INTERVAL = integer(1, 2**31 - 1)  # netx's reset_interval / reset_offset (Lava int Vars)
RESET_OFFSET = integer(0, 2**31 - 1)
SCORE = number(0.0, 1.0)


NUM_LAYERS = integer(1, 2**31 - 1)  # netx's num_layers: the first N blocks of the file


def num_layers_option(prefix: str = ""):
    """``--num-layers N``: netx's ``num_layers``, the first N blocks (HDF5 groups) of the file."""
    return click.option(
        "--num-layers", type=NUM_LAYERS, default=None,
        help=_help(prefix, "read only the first N blocks of the file (HDF5 groups layer/0 .. "
                   "layer/N-1), as netx's num_layers does (default: all); e.g. 5 for lava-dl's "
                   "ntidigits.net, whose last block is an average netx does not build."),
    )  # fmt: skip


def _help(prefix: str, help_: str) -> str:
    return prefix + help_ if prefix else help_[0].upper() + help_[1:]


def netx_run_options(prefix: str = "", steps_help: str = ""):
    """The options of a run of a netx file (``emulate``, ``verify NET``, ``energy NET``), each
    defined once: ``--steps``, ``--input-message-bits``, ``--reset-interval``,
    ``--reset-offset``, ``--num-layers``; ``prefix`` starts their help (``"NET: "`` where the
    command also takes a DEPLOY), ``steps_help`` ends that of ``--steps``."""
    options = (
        click.option("--steps", type=STEPS, help=_help(prefix, "time steps (default: the "
                     "input's; a shorter input repeats, as Lava's RingBuffer does" + steps_help
                     + ").")),
        click.option("--input-message-bits", type=MESSAGE_BITS, default=None,
                     help=_help(prefix, "graded input width for a file whose first layer is a "
                     "synapse (0 = binary; an SDNN input layer's comes from the file).")),
        click.option("--reset-interval", type=RESET_INTERVAL, default=None,
                     help=_help(prefix, "netx's reset_interval for CUBA layers (default: no "
                     "reset).")),
        click.option("--reset-offset", type=RESET_OFFSET, default=0, show_default=True,
                     help=_help(prefix, "netx's reset_offset.")),
        num_layers_option(prefix),
    )  # fmt: skip

    def decorate(command):
        for option in reversed(options):
            command = option(command)
        return command

    return decorate


WORKERS = integer(1, 1024)


def parallel_options(command):
    """``--workers N`` and ``--cluster ADDRESS``, the frames-in-parallel options of ``eval``,
    ``energy``, ``run`` and ``verify`` (``snn_deploy.parallel``), defined once."""
    options = (
        click.option("--workers", type=WORKERS, default=None,
                     help="Frames in parallel on N local processes (default 1; with --cluster: "
                     "N actors, default one per CPU of the cluster). Results are the same "
                     "bytes as one process's."),
        click.option("--cluster", metavar="ADDRESS", default=None,
                     help="Frames in parallel on an existing Ray cluster: ray://HOST:PORT (Ray "
                     "Client), HOST:PORT, or auto (RAY_ADDRESS, else the cluster `ray start` "
                     "began here). Needs the `cluster` extra (Ray)."),
    )  # fmt: skip
    for option in reversed(options):
        command = option(command)
    return command
