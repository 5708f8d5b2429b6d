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

"""ament_pep257 over the package, as ros2 packages do (Google docstring convention).

Skipped where ament_pep257 is not installed (off ROS), by a mark and not by a skip
at import: launch_testing's pytest plugin imports every test module during collection, and a
skip raised there would end the collection of all the other test files too.
"""

from importlib.util import find_spec

import pytest


@pytest.mark.linter
@pytest.mark.pep257
@pytest.mark.slow
@pytest.mark.skipif(find_spec('ament_pep257') is None,
                    reason='ament_pep257 is not installed')
def test_pep257():
    from ament_pep257.main import main
    # Google-style docstrings (Args:/Returns:/Raises:), whose sections ament's default
    # convention would read as numpy sections; missing docstrings ignored, as ament does.
    rc = main(argv=['--convention', 'google', '--add-ignore', 'D100', 'D101', 'D102', 'D103',
                    'D104', 'D105', 'D106', 'D107', '--', '.', 'test'])
    assert rc == 0, 'Found code style errors / warnings'
