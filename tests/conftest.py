import logging

import pytest


@pytest.fixture(autouse=True)
def root_logger_as_it_was():
    """A test that calls navrun's main() in-process configures logging onto the stderr pytest
    captured for it, which is closed after the test: later tests' log lines would fail there."""
    root = logging.getLogger()
    handlers, level = root.handlers[:], root.level
    yield
    root.handlers[:] = handlers
    root.setLevel(level)
