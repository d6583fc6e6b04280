"""Fixtures shared by the test files."""

from __future__ import annotations

import signal

import pytest


@pytest.fixture
def default_sigint():
    """Python's own SIGINT handler for the test (the one a command line runs with), restored after."""
    saved = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, saved)
