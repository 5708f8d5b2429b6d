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

"""The Fast DDS profile every node process of the package starts with (no rclpy here).

config/fastdds_profiles.xml changes only the participant discovery timing: 10 initial
announcements 50 ms apart, then one every 0.25 s instead of 3 s, and a lease of 10 s
instead of 20 s. A controller restarted after SIGKILL takes the killed one's shared-memory
port, which the others still hold as the killed one's for a while (eProsima/Fast-DDS #4737);
what reaches it meanwhile is lost, and parts of discovery are sent again only with the
periodic announcements (how much of the gain comes from which part is not known:
docs/can.md). With Fast DDS' 3 s the restarted controller of the fault
suite got its inputs 0.8 s to never after its start-up line; with 0.25 s it commanded again
0.20-0.59 s after it in 25 of 26 runs, 1.61 s once (docs/can.md).

:func:`apply_default_profile` runs in each node process before ``rclpy.init``
(:func:`hydroservo_ros.nodes.common.run_nodes`). It leaves the environment alone where the
user chose a profile (``FASTRTPS_DEFAULT_PROFILES_FILE``, read by the Fast DDS 2.14 of
Jazzy, or ``FASTDDS_DEFAULT_PROFILES_FILE``, Fast DDS 3) or another middleware
(``RMW_IMPLEMENTATION`` not rmw_fastrtps_*). To run the nodes with Fast DDS' defaults, point
``FASTRTPS_DEFAULT_PROFILES_FILE`` at a profile file of your own.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import MutableMapping

#: The variable Fast DDS 2.x (ROS 2 Jazzy) reads its XML profiles file from.
PROFILES_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
#: Fast DDS 3's name of it: set by the user, it too means "a profile was chosen".
FASTDDS3_PROFILES_ENV = 'FASTDDS_DEFAULT_PROFILES_FILE'
#: The shipped profile, in the package's config directory.
PROFILE_FILE = 'fastdds_profiles.xml'


def apply_default_profile(environ: MutableMapping[str, str] | None = None) -> Path | None:
    """Point Fast DDS at the shipped profile unless a profile or another RMW was chosen.

    Args:
        environ: The environment to read and change (default: ``os.environ``, which the
            process's Fast DDS reads when ``rclpy.init`` creates its participant).

    Returns:
        The profile's path when it was set, else None (the environment is unchanged).
    """
    from hydroservo_ros.model.parameters import default_config_path
    env = os.environ if environ is None else environ
    if env.get(PROFILES_ENV) or env.get(FASTDDS3_PROFILES_ENV):
        return None
    rmw = env.get('RMW_IMPLEMENTATION', '').strip()
    if rmw and not rmw.startswith('rmw_fastrtps'):
        return None
    path = default_config_path(PROFILE_FILE)
    if not path.is_file():
        return None
    env[PROFILES_ENV] = str(path)
    return path
