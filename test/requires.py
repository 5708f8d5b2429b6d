# Copyright 2026 hydroservo_ros contributors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""Skip marks for tests that need an optional package, for a module's ``pytestmark``.

Never ``pytest.importorskip`` or ``pytest.skip`` at module level: launch_testing's pytest
plugin imports every test module while the test *directory* is collected, and a module that
skips then skips the whole directory (test_suite_guards.py checks it).
"""

from importlib.util import find_spec

import pytest

#: Why a package may be missing, for the skip reason.
WHY = {'rclpy': 'real rclpy (the ros extra: ros-jazzy-rclpy)',
       'launch': 'launch (../shared/ros2-jazzy/install.sh)',
       'launch_ros': 'launch_ros (../shared/ros2-jazzy/install.sh)',
       'distributed': 'dask.distributed (the distributed extra)'}


def _installed(name: str) -> bool:
    """Whether ``name`` is an installed package, not only a directory of that name.

    The checkout's own ``launch/`` folder (the launch files) is found as a namespace package
    ``launch`` from the repository root, where ROS's launch is not installed.
    """
    spec = find_spec(name)
    return spec is not None and spec.origin is not None


def requires(*modules: str) -> pytest.MarkDecorator:
    """Return a mark that skips a test where one of ``modules`` is not installed."""
    missing = [name for name in modules if not _installed(name)]
    return pytest.mark.skipif(bool(missing), reason='needs ' + ', '.join(
        WHY.get(name, name) for name in missing))
