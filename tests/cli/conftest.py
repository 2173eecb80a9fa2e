"""Fixtures of the command-line tests: the folder of hostile files (the runner: tests/)."""

import pytest

from tests.cli._hostile import make_scratch, release


@pytest.fixture(scope='module')
def scratch(tmp_path_factory):
    """Yield the folder of hostile files and its placeholders (tests/cli/_hostile.py)."""
    root = tmp_path_factory.mktemp('bad_input')
    places = make_scratch(root)
    yield root, places
    release(root)
