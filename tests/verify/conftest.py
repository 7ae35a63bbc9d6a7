"""Verify tests: single-threaded torch (shared CI cores)."""

import torch

torch.set_num_threads(1)
