"""Where ``ros2 run PKG EXE`` finds an executable, without importing rclpy.

Apart from the node harness (:mod:`tests.integration._harness`, which uses it) so that a test
module that only runs an executable's command line, and starts no DDS participant, is not
taken for a DDS test by conftest.py (whose rule looks at what a module imports).
"""

import os

from ament_index_python.packages import get_package_prefix


def executable(package: str, name: str) -> str:
    """Path of ``name`` as ``ros2 run package name`` resolves it (ament index)."""
    path = os.path.join(get_package_prefix(package), 'lib', package, name)
    assert os.path.isfile(path) and os.access(path, os.X_OK), \
        f'{package}/{name}: no executable at {path} (ament index prefix of {package})'
    return path
