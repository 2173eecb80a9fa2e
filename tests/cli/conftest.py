"""Fixtures of the command-line tests: the fork runner, the folder of hostile files."""

import pytest

from tests.cli._forkrun import cli_runner  # noqa: F401  the session's runner
from tests.cli._hostile import make_scratch, release


@pytest.fixture(scope='module')
def scratch(tmp_path_factory):
    """Yield the folder of hostile files and its placeholders (tests/cli/_hostile.py)."""
    root = tmp_path_factory.mktemp('bad_input')
    places = make_scratch(root)
    yield root, places
    release(root)
