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

"""``python -m hydroservo_ros rig-emulator`` as a process: SIGINT and SIGTERM stop it cleanly.

The process is started as a background job of a non-interactive shell would be: SIGINT set
to SIG_IGN before exec (which the process inherits), in a session of its own. It runs on the
``virtual`` interface, which it opens alone (nothing leaves the process). A stop must print
the summary, shut the bus down and exit with code 0. Bus traffic across processes is checked
by test_can_cross_process.py.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time
import uuid

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _background_job():
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # what `cmd &` in `sh -c` does


def start_rig(log_path):
    """Start the rig emulator with SIGINT ignored; return the Popen (output in log_path)."""
    env = dict(os.environ, PYTHONUNBUFFERED='1',
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    log = open(log_path, 'wb')
    try:
        return subprocess.Popen(
            [sys.executable, '-m', 'hydroservo_ros', 'rig-emulator', '--interface', 'virtual',
             '--channel', f'rig-proc-{uuid.uuid4().hex[:8]}'],
            cwd=ROOT, env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
            preexec_fn=_background_job, start_new_session=True)
    finally:
        log.close()                                     # the child holds its own copy


def wait_for_text(proc, log_path, text, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if text in log_path.read_text(errors='replace'):
            return True
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    return text in log_path.read_text(errors='replace')


@pytest.mark.slow
@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_rig_emulator_stops_on_signal_with_summary_and_exit_code_0(tmp_path, signum):
    log_path = tmp_path / 'rig.log'
    proc = start_rig(log_path)
    try:
        assert wait_for_text(proc, log_path, 'rig-emulator on virtual:', 60.0), \
            log_path.read_text()
        time.sleep(0.5)                                     # let it send some frames
        proc.send_signal(signum)
        rc = proc.wait(timeout=20.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10.0)
    out = log_path.read_text(errors='replace')
    assert rc == 0, out
    summary = out.strip().splitlines()[-1]
    assert summary.startswith(f'rig-emulator stopped by {signum.name} at t = '), out
    assert 'bus shut down' in summary, summary
    counts = dict(item.split('=') for item in summary.split('; ')[1].split(', '))
    assert int(counts['frames_tx']) > 0, summary        # it ran: sensor and status frames
    assert 'Traceback' not in out, out


def test_the_background_job_start_does_ignore_sigint():
    """The set-up above is what it claims: a child started so inherits SIGINT ignored."""
    out = subprocess.run([sys.executable, '-c', 'import signal; print(signal.getsignal('
                          'signal.SIGINT) is signal.SIG_IGN)'], preexec_fn=_background_job,
                         capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == 'True', out
