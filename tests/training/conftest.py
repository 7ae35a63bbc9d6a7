"""Fixtures of the training tests (helpers in training_fixtures.py)."""

import pytest
from training_fixtures import write_tiny_kitti


@pytest.fixture(scope="session")
def tiny_kitti(tmp_path_factory):
    root = tmp_path_factory.mktemp("tiny_kitti")
    write_tiny_kitti(root)
    return root
