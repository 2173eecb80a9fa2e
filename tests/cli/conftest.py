"""Fixtures of the command-line tests: the fork runner of tests/cli/_forkrun.py."""

from tests.cli._forkrun import cli_runner  # noqa: F401  the session's runner
