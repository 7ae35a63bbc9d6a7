"""Emulator tests run single-threaded: the CI machine's two cores are shared, and torch's
OpenMP threads stall badly when another process holds a core."""

import torch

torch.set_num_threads(1)
