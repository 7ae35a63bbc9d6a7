"""Validation of options shared by several commands (imports nothing heavy at module level)."""

from __future__ import annotations

import re

from snn_deploy.errors import UserError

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
            raise UserError(f"{option} {device}: this machine has {count} CUDA device(s)")
    return device
