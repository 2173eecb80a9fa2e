"""Helpers for the cross-package and integration tests in tests/.

The DDS isolation (a reserved ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) and the
`ros_env` / `ros_domain_id` fixtures live in the repository-root conftest.py, so that they
apply to src/*/test as well; they are available here without an import.
"""

from pathlib import Path

import pytest

from tests.cli._forkrun import cli_runner  # noqa: F401  one command runner per session

REPO_ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope='session')
def repo_root():
    """Return the checkout's top-level directory (where README.md and config/ are)."""
    return REPO_ROOT
