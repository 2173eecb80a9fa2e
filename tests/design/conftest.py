"""In a test, the design commands cache their simulated points under the test's directory.

Like the chart's: never in the user's cache.
"""

import pytest


@pytest.fixture(autouse=True)
def _own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv('XDG_CACHE_HOME', str(tmp_path / 'cache'))
