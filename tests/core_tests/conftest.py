"""Fixtures shared by the core test modules."""

import pytest

from core import synthetic


@pytest.fixture(scope="session")
def walk_group():
    """Four synthetic walks of 60-72 frames (seed 5): the group the generation tests hold clips out of."""
    return synthetic.make_group("walk", 4, n_frames=(60, 72), seed=5)
