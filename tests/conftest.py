"""Fixtures shared by the test files."""

import os

# One OpenMP thread for torch in every test process and in the commands the tests start (they inherit the
# environment): the suite runs one worker per core (pyproject.toml), and its tiny models gain nothing from more.
os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest
import torch


@pytest.fixture
def one_thread():
    """One torch thread: tiny models run fastest on one, and on a busy 2-core machine two mostly wait for each
    other (and fight the other tests for the cores)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
