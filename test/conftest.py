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

"""Shared pytest fixtures of the hydroservo_ros tests.

The DDS environment of the whole test session is set here, at import, before any test module
can import rclpy: Fast DDS over shared memory only (no datagram leaves or even enters the
network stack), localhost discovery as a second fence, and a random ROS_DOMAIN_ID so that two
test sessions on one machine do not see each other's nodes. Every process a test starts
inherits it.

Add new fixtures in their own clearly marked section below.
"""

import contextlib
import os
import random
import shutil
import sys
import time
from typing import Any, Iterator

import pytest

_TEST_DIR = os.path.dirname(os.path.abspath(__file__))

if _TEST_DIR not in sys.path:
    sys.path.insert(0, _TEST_DIR)  # makes the test helpers (ros_harness, ...) importable


# --- DDS: this machine only, shared memory only (set before rclpy loads) ------------------------
os.environ['FASTDDS_BUILTIN_TRANSPORTS'] = 'SHM'
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_LOCALHOST_ONLY', None)           # deprecated in Jazzy; the range above rules
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 232))  # all valid on Linux
os.environ['RCUTILS_COLORIZED_OUTPUT'] = '0'
os.environ.setdefault('ROS_LOG_DIR', os.path.join(os.environ.get('TMPDIR', '/tmp'),
                                                  f'hydroservo-test-ros-log-{os.getpid()}'))

if 'rclpy' in sys.modules:  # pragma: no cover - a plugin imported it before the DDS setup
    raise RuntimeError('rclpy was imported before test/conftest.py set the DDS environment')


_crash_file: Any = None


def pytest_addoption(parser: pytest.Parser) -> None:
    """Add ``--slow`` (CI and the README's test command give it) and ``--realtime``."""
    parser.addoption('--slow', action='store_true', default=False,
                     help='also run the tests marked slow (process graphs, numerical reference '
                          'runs; about 3/4 of the time); without it they are deselected')
    parser.addoption('--extended', action='store_true', default=False,
                     help='also run the tests marked extended: more variants of process '
                          'tests whose mechanism a CI test covers (signal x executor pairs, '
                          'a second launch or CLI verb); without it they are deselected')
    parser.addoption('--realtime', action='store_true', default=False,
                     help='also run the tests marked realtime: the 1 kHz graph as real '
                          'processes, which hold only on a quiet machine that keeps the rate '
                          '(bench --ros measures it); without it they are deselected')


@pytest.hookimpl(trylast=True)
def pytest_configure(config: pytest.Config) -> None:
    """Register the marks: ament_lint_auto's names and ``slow``; a crash dump file for CI.

    With $HYDROSERVO_TEST_TRACE set (CI), a segfault of the pytest process writes every
    thread's Python stack to ``$HYDROSERVO_TEST_TRACE.crash``: pytest's own faulthandler
    writes to stderr, which its fd capture holds in a temporary file that dies with the
    process (a crash in a node test printed no stack in CI). After pytest's plugin, which
    would take the handler back.
    """
    path = os.environ.get('HYDROSERVO_TEST_TRACE')
    if path:
        import faulthandler
        global _crash_file
        _crash_file = open(path + '.crash', 'w', encoding='utf-8')  # noqa: SIM115 - session
        faulthandler.enable(file=_crash_file, all_threads=True)
    for mark in ('linter', 'flake8', 'pep257', 'copyright'):
        config.addinivalue_line('markers', f'{mark}: ament {mark} test')
    config.addinivalue_line('markers', 'slow: a test of 3 s or more (process graphs, reference '
                                       'runs); deselected unless --slow is given')
    config.addinivalue_line('markers', 'realtime: needs a machine that keeps the 1 kHz graph '
                                       'as real processes; deselected unless --realtime')
    config.addinivalue_line('markers', 'extended: another variant of a process test that CI '
                                       'covers; deselected unless --extended')


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Deselect the tests marked slow, extended or realtime unless their option (or ``-m``) asks.

    A realtime or extended test is kept by its own option alone (it is slow too): ``--slow``
    (what CI gives) keeps neither.
    """
    expression = config.getoption('-m') or ''

    def wanted(mark: str) -> bool:
        return bool(config.getoption(f'--{mark}')) or mark in expression

    def kept(item: pytest.Item) -> bool:
        own = [m for m in ('realtime', 'extended') if item.get_closest_marker(m)]
        if own:
            return all(wanted(m) for m in own)
        return wanted('slow') or not item.get_closest_marker('slow')

    dropped = [item for item in items if not kept(item)]
    if dropped:
        config.hook.pytest_deselected(items=dropped)
        items[:] = [item for item in items if kept(item)]


def pytest_runtest_logstart(nodeid: str, location: Any) -> None:
    """Append the start time and id of each test to $HYDROSERVO_TEST_TRACE (CI sets it).

    A crash of the pytest process (a segfault in a middleware library) prints no report;
    the file's last line then names the test it happened in. The times show where a run's
    minutes go.
    """
    path = os.environ.get('HYDROSERVO_TEST_TRACE')
    if path:
        with open(path, 'a', encoding='utf-8') as trace:
            trace.write(f'{time.time():.3f} {nodeid}\n')


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Stop the ros2 daemon of this session's domain, if a CLI test started one."""
    ros2 = os.path.join(os.path.dirname(sys.executable), 'ros2')
    if os.path.exists(ros2) and os.environ.get('_HYDROSERVO_ROS2_DAEMON_USED'):
        import subprocess
        subprocess.run([ros2, 'daemon', 'stop'], capture_output=True, timeout=30,
                       stdin=subprocess.DEVNULL)


# --- real ROS: an in-process graph on real rclpy -------------------------------------------------
# test/ros_harness.py: the graph (context, executor, a probe node that talks to the node under
# test through DDS only) and real node processes.

@pytest.fixture(autouse=True)
def _default_scheduler() -> Iterator[None]:
    """Fail a test that leaves this process under a real-time policy or limit, and undo it.

    A node's or the rig emulator's ``realtime_priority`` (the loop's nodes: 50) is for their
    own processes. Run in this one, it would put the test process and every process it
    starts (the overload test's busy loops too) under SCHED_FIFO, with its RLIMIT_RTTIME:
    once, in a CI-like run, two such busy loops starved the machine.
    """
    import resource
    limit = getattr(resource, 'RLIMIT_RTTIME', None)          # Linux
    rttime = resource.getrlimit(limit) if limit is not None else None
    yield
    if limit is not None and resource.getrlimit(limit) != rttime:
        resource.setrlimit(limit, rttime)
        pytest.fail('the test left an RLIMIT_RTTIME on the test process (set_realtime_priority '
                    'run in this process)')
    if hasattr(os, 'sched_getscheduler') and os.sched_getscheduler(0) != os.SCHED_OTHER:
        from hydroservo_ros.scheduling import reset_scheduling
        reset_scheduling()
        pytest.fail('the test left the test process under a real-time scheduling policy '
                    '(realtime_priority of a node or the emulator run in this process)')


@pytest.fixture
def ros(processes: Any) -> Iterator[Any]:
    """Yield a :class:`ros_harness.RosGraph` on real rclpy; destroyed after the test.

    It depends on ``processes`` so that it is destroyed first, while the test's node
    processes still run. The pytest process crashed (SIGSEGV in rclpy's destroy_node, in
    the rmw layer) in the teardown of two tests that leave a node process running: the
    processes fixture had just killed it, and Fast DDS was removing its participant while
    the probe's node was destroyed.
    """
    from ros_harness import RosGraph
    graph = RosGraph()
    try:
        yield graph
    finally:
        graph.close()


@pytest.fixture
def processes(tmp_path: Any) -> Iterator[Any]:
    """Yield ``start(argv, **kwargs)`` for :class:`ros_harness.NodeProcess`; all killed after."""
    from ros_harness import NodeProcess
    started: list[NodeProcess] = []

    def start(argv: Any, **kwargs: Any) -> NodeProcess:
        kwargs.setdefault('log_dir', tmp_path / 'proc')
        proc = NodeProcess(argv, **kwargs)
        started.append(proc)
        return proc
    try:
        yield start
    finally:
        for proc in started:
            proc.close()


@pytest.fixture(scope='session')
def ros2_cli() -> str:
    """Return the path of the ``ros2`` command (launch, ros2cli from ../shared/ros2-jazzy)."""
    ros2 = os.path.join(os.path.dirname(sys.executable), 'ros2')
    if not os.path.exists(ros2) or shutil.which('ros2', path=os.path.dirname(ros2)) is None:
        pytest.skip('ros2cli and launch are not installed in this venv: run '
                    '../shared/ros2-jazzy/install.sh VENV_PYTHON (CI does)')
    os.environ['_HYDROSERVO_ROS2_DAEMON_USED'] = '1'
    return ros2


@pytest.fixture(scope='session')
def ros_package(tmp_path_factory: pytest.TempPathFactory) -> str:
    """Return the prefix where ``ros2 run`` / ``ros2 launch`` find hydroservo_ros.

    A pip install (CI's) or a colcon install is used as it is: the tests then check the real
    installed layout (share/, lib/hydroservo_ros). An editable install (``pip install -e``)
    installs no data files; for it an overlay prefix is made here from the source tree (share
    files linked, lib/hydroservo_ros scripts exec'ing the console scripts) and put first on
    AMENT_PREFIX_PATH, which every process the tests start inherits.
    """
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError
    try:
        return get_package_prefix('hydroservo_ros')
    except PackageNotFoundError:
        pass
    from pathlib import Path
    root = Path(_TEST_DIR).parent
    prefix = tmp_path_factory.mktemp('ament_overlay')
    index = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages'
    index.mkdir(parents=True)
    (index / 'hydroservo_ros').write_text('')
    share = prefix / 'share' / 'hydroservo_ros'
    share.mkdir()
    for name in ('package.xml', 'config'):
        (share / name).symlink_to(root / name)
    # ros2 launch finds launch files with os.walk, which does not enter a linked directory.
    (share / 'launch').mkdir()
    for path in (root / 'launch').glob('*.py'):
        (share / 'launch' / path.name).symlink_to(path)
    lib = prefix / 'lib' / 'hydroservo_ros'
    lib.mkdir(parents=True)
    for script in (root / 'scripts').iterdir():
        target = lib / script.name
        target.write_text(f'#!/bin/sh\nexec "{Path(sys.executable).parent / script.name}" "$@"\n')
        target.chmod(0o755)
    os.environ['AMENT_PREFIX_PATH'] = os.pathsep.join(
        p for p in (str(prefix), os.environ.get('AMENT_PREFIX_PATH', '')) if p)
    return str(prefix)


# --- a private network namespace (CAN over udp_multicast across processes) -------------------
# ../shared/can-testing-notes.md: multicast only inside a namespace the test makes itself, so no
# datagram can leave the machine. Needs root; skips cleanly where `ip netns add` fails.

def _ip(*cmd: str) -> Any:
    import subprocess
    return subprocess.run(list(cmd), capture_output=True, text=True, timeout=10.0)


@contextlib.contextmanager
def _network_namespace() -> Iterator[str]:
    """Make a network namespace with multicast on loopback; skip where that fails; delete it."""
    import subprocess
    import uuid
    pytest.importorskip('msgpack', reason='python-can[multicast] (msgpack) is not installed')
    if shutil.which('ip') is None:
        pytest.skip('iproute2 (ip) is not installed')
    name = f'hs-test-{uuid.uuid4().hex[:8]}'
    try:
        added = _ip('ip', 'netns', 'add', name)
    except (OSError, subprocess.TimeoutExpired) as exc:
        pytest.skip(f'ip netns add failed: {exc}')
    if added.returncode != 0:
        pytest.skip(f'ip netns add failed (needs root): {added.stderr.strip()}')
    try:
        for cmd in (('ip', 'link', 'set', 'lo', 'up'),
                    ('ip', 'link', 'set', 'lo', 'multicast', 'on'),
                    ('ip', 'route', 'add', '224.0.0.0/4', 'dev', 'lo')):
            res = _ip('ip', 'netns', 'exec', name, *cmd)
            if res.returncode != 0:
                pytest.skip(f'cannot set up namespace {name}: {" ".join(cmd)}: '
                            f'{res.stderr.strip()}')
        yield name
    finally:
        _ip('ip', 'netns', 'del', name)


@pytest.fixture
def netns() -> Iterator[str]:
    """Yield the name of a new network namespace with multicast on loopback; deleted after."""
    with _network_namespace() as name:
        yield name


@pytest.fixture(scope='module')
def netns_module() -> Iterator[str]:
    """Like ``netns``, one namespace for all the tests of a module (one graph, many checks)."""
    with _network_namespace() as name:
        yield name
