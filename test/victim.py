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

"""A normal process on one CPU that measures how long something else kept it off that CPU."""

import subprocess
import sys

#: At the default scheduler on CPU argv[1] for argv[2] s: a busy loop that prints the longest
#: time it did not run (whatever else runs on that CPU delays it).
VICTIM = r"""
import os, sys, time
os.sched_setaffinity(0, {int(sys.argv[1])})
print('ready', flush=True)
last = time.monotonic(); end = last + float(sys.argv[2]); worst = 0.0
while last < end:
    now = time.monotonic(); worst = max(worst, now - last); last = now
print(worst, flush=True)
"""


def start_victim(cpu: int, seconds: float) -> subprocess.Popen:
    """Start the victim on ``cpu`` for ``seconds``; return it once it runs."""
    victim = subprocess.Popen([sys.executable, '-c', VICTIM, str(cpu), str(seconds)],
                              stdout=subprocess.PIPE, text=True)
    assert victim.stdout.readline().strip() == 'ready'
    return victim


def longest_stall(victim: subprocess.Popen) -> float:
    """Wait for the victim; return the longest time it was kept off its CPU [s]."""
    return float(victim.communicate(timeout=60)[0])
