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

"""Real rclpy: a node process stopped by repeated SIGINTs exits 0, without a traceback.

Ctrl-C in a terminal running ``ros2 launch`` reaches every node, and launch then sends each
node a SIGINT of its own: a node gets two or more. A SIGINT that arrives while the process is
exiting (Fast DDS' teardown at exit takes seconds on a loaded machine) used to hit Python's
default handler, which printed a ``KeyboardInterrupt`` traceback or killed the process with
exit code -2, and launch reported the node as failed.
"""

import signal
import time

import pytest
from requires import requires

pytestmark = requires('rclpy')


def test_repeated_sigint_exits_cleanly(processes):
    node = processes(['reference', '--ros-args', '-p', 'rate:=50.0'])
    assert node.wait_for_output('sine reference on', timeout=60.0), node.output()
    time.sleep(0.5)
    deadline = time.monotonic() + 60.0
    signals = 0
    while node.proc.poll() is None and time.monotonic() < deadline:
        node.send_signal(signal.SIGINT, group=False)   # as the terminal, then launch, ...
        signals += 1
        time.sleep(0.05)
    code = node.proc.wait(timeout=5.0)
    out = node.output()
    # The spin loop notices a stop request within 0.1 s, so a second SIGINT always came.
    assert signals >= 2, f'the node exited after the first SIGINT already: {out}'
    assert code == 0, f'exit code {code} after {signals} SIGINTs:\n{out}'
    assert 'Traceback' not in out and 'KeyboardInterrupt' not in out, out


@pytest.mark.parametrize('where', ['nodes', 'emulator'])
def test_a_second_signal_inside_the_first_handlers_event_set_returns(where):
    """The CI hang: a second SIGINT while the first handler held the stop Event's lock.

    Signal handlers run in the main thread between two bytecodes, so a second signal can
    interrupt the first handler inside ``Event.set``; a second ``Event.set`` then waits for
    the lock the same thread holds. Here the lock is held, as the first handler held it,
    and the second signal's handler must return.
    """
    import threading
    if where == 'nodes':
        from hydroservo_ros.nodes.common import _StopFlag
        flag = _StopFlag()
        event = flag.event
    else:
        from hydroservo_ros.can.emulator import _StopOnSignal

        class Emulator:

            def __init__(self):
                self.event = threading.Event()

            def request_stop(self):
                self.event.set()
        flag, emulator = _StopOnSignal(), Emulator()
        flag.attach(emulator)
        event = emulator.event
    flag.signum = signal.SIGINT                  # the first handler got this far

    def second_signal():
        with event._cond:                        # ... and is inside Event.set
            flag._handle(signal.SIGTERM, None)
    thread = threading.Thread(target=second_signal, daemon=True)
    thread.start()
    thread.join(5.0)
    assert not thread.is_alive(), 'the second handler waits for the lock its thread holds'
    assert flag.signum == signal.SIGINT
