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

"""The Fast DDS profile every node process starts with (hydroservo_ros.dds_profile).

Its effect, a killed and restarted controller commanding again within 2 s, is measured by
test_can_fault_suite.py on real processes (which also checks that each node logged it and
that Fast DDS parsed it); here: when it is applied, and that the file says what the docs say.
"""

from pathlib import Path
import xml.etree.ElementTree as ET

from hydroservo_ros.dds_profile import (apply_default_profile, FASTDDS3_PROFILES_ENV,
                                        PROFILE_FILE, PROFILES_ENV)
import pytest

NS = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def test_applied_where_nothing_was_chosen():
    env = {}
    path = apply_default_profile(env)
    assert path is not None and path.name == PROFILE_FILE and path.is_file()   # installed
    assert env == {PROFILES_ENV: str(path)}


@pytest.mark.parametrize('env', [
    {PROFILES_ENV: '/etc/my_profile.xml'},
    {FASTDDS3_PROFILES_ENV: '/etc/my_profile.xml'},
    {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'},
    {'RMW_IMPLEMENTATION': 'rmw_zenoh_cpp'},
])
def test_the_users_choice_is_left_alone(env):
    before = dict(env)
    assert apply_default_profile(env) is None
    assert env == before


@pytest.mark.parametrize('rmw', ['rmw_fastrtps_cpp', 'rmw_fastrtps_dynamic_cpp', ''])
def test_applied_for_fast_dds(rmw):
    env = {'RMW_IMPLEMENTATION': rmw}
    assert apply_default_profile(env) is not None and PROFILES_ENV in env


def _seconds(element):
    return (float(element.findtext('p:sec', '0', NS))
            + 1e-9 * float(element.findtext('p:nanosec', '0', NS)))


def test_the_profile_changes_the_discovery_timing_only():
    path = apply_default_profile({})
    root = ET.parse(Path(path)).getroot()
    participants = root.findall('p:participant', NS)
    assert len(participants) == 1 and participants[0].get('is_default_profile') == 'true'
    rtps = participants[0].find('p:rtps', NS)
    assert [child.tag.split('}')[1] for child in rtps] == ['builtin']   # no transports, QoS
    discovery = rtps.find('p:builtin/p:discovery_config', NS)
    initial = discovery.find('p:initialAnnouncements', NS)
    assert int(initial.findtext('p:count', '', NS)) == 10
    assert _seconds(initial.find('p:period', NS)) == pytest.approx(0.05)
    assert _seconds(discovery.find('p:leaseAnnouncement', NS)) == pytest.approx(0.25)
    assert _seconds(discovery.find('p:leaseDuration', NS)) == pytest.approx(10.0)
    assert len(root.findall('p:*', NS)) == 1      # the participant profile, nothing else
