"""Verify tests: single-threaded torch (shared CI cores), and the emulator's netx fixtures."""

import sys
from pathlib import Path

import torch

torch.set_num_threads(1)
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "emulator"))
