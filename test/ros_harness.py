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

"""Real-ROS test helpers: an in-process graph on real rclpy, and node processes.

:class:`RosGraph` (fixture ``ros``, see conftest.py) owns one rclpy ``Context``, a
``SingleThreadedExecutor`` and a *probe* node of the test. The node under test is built from
its real class with the command line ``ros2 run`` would give it (``cli_args``), added to the
same executor, and talked to only through DDS: the probe publishes its inputs, subscribes to
its outputs and to /rosout (its log lines), and sets parameters through the node's
``set_parameters`` service, as ``ros2 param set`` does.

:class:`NodeProcess` starts a console script (or ``ros2 ...``) as a real process in its own
session, so a signal reaches the whole process group as Ctrl-C in a terminal does, and keeps
its output in a file.

The DDS environment (shared-memory transport only, a random ROS_DOMAIN_ID) is set by
conftest.py before rclpy is imported; every process started here inherits it.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import time
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence
import uuid

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
#: The console scripts of the package, where pip (or the CI venv) put them.
BIN = Path(sys.executable).parent

SEVERITY = {'DEBUG': 10, 'INFO': 20, 'WARN': 30, 'ERROR': 40, 'FATAL': 50}


@contextlib.contextmanager
def private_domain() -> Iterator[int]:
    """Run the block in a ROS domain of its own (101-232), restored afterwards.

    Outside conftest.py's 1-100: other test sessions on the machine (random domains in
    1-100) run plant_sim and controllers too, and one in the same domain would join this
    graph. Processes started inside inherit it.
    """
    previous = os.environ.get('ROS_DOMAIN_ID')
    domain = random.SystemRandom().randint(101, 232)
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    try:
        yield domain
    finally:
        if previous is None:
            os.environ.pop('ROS_DOMAIN_ID', None)
        else:
            os.environ['ROS_DOMAIN_ID'] = previous


def ros_args(*files: Path | str, **params: Any) -> list[str]:
    """Return ``--ros-args`` with ``--params-file`` for each file and ``-p name:=value``."""
    args = ['--ros-args']
    for path in files:
        args += ['--params-file', str(path)]
    for name, value in params.items():
        if isinstance(value, bool):
            value = 'true' if value else 'false'
        args += ['-p', f'{name}:={value}']
    return args


class RosGraph:
    """One rclpy context with an executor and the test's probe node (see module docstring)."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.executor = SingleThreadedExecutor(context=self.context)
        from rclpy.executors import TimeoutObject
        # Every spin_once gets this one object: rclpy's executor keeps the ready callbacks of
        # its last wait only while spin_once is called with the same arguments. A new float
        # each call makes it wait anew after every callback and run the first ready entity
        # only, which starves the later subscriptions of a node (rclpy's own
        # spin_until_future_complete uses a TimeoutObject for the same reason).
        self._timeout = TimeoutObject(0.0)
        self.probe = self._probe_node()
        self.executor.add_node(self.probe)
        self.nodes: list[Any] = []
        self.rosout: list[Any] = []
        self._publishers: dict[str, Any] = {}
        self._collected: dict[str, list[Any]] = {}
        self._param_clients: dict[str, Any] = {}
        from rcl_interfaces.msg import Log
        from rclpy.qos import DurabilityPolicy, QoSProfile
        # Transient local as rcl's /rosout publishers: a line logged before discovery
        # matched the probe (a node's first 0.5 s on a busy machine) still arrives.
        self.probe.create_subscription(
            Log, '/rosout', self.rosout.append,
            QoSProfile(depth=1000, durability=DurabilityPolicy.TRANSIENT_LOCAL))

    def _probe_node(self) -> Any:
        from rclpy.node import Node
        return Node(f'probe_{uuid.uuid4().hex[:8]}', context=self.context,
                    use_global_arguments=False, start_parameter_services=False)

    # -- the nodes under test ------------------------------------------------------------------
    def start(self, cls: type, *files: Path | str, add: bool = True, **params: Any) -> Any:
        """Build node class ``cls`` as ``ros2 run`` would, with these files and ``-p`` values.

        The node joins the executor (``add``), so spinning the graph runs its callbacks.
        """
        node = cls(context=self.context, cli_args=ros_args(*files, **params))
        self.nodes.append(node)
        if add:
            self.executor.add_node(node)
        return node

    def remove(self, node: Any) -> None:
        """Take ``node`` out of the executor and destroy it."""
        if node in self.nodes:
            self.nodes.remove(node)
        self.executor.remove_node(node)
        node.destroy_node()

    # -- spinning ------------------------------------------------------------------------------
    def spin_once(self, timeout: float = 0.0) -> None:
        """Run at most one ready callback, waiting up to ``timeout`` seconds for one.

        Callbacks found ready by one wait all run, one per call, before the next wait (in
        the order of the nodes' entities), as in ``rclpy.spin``.
        """
        self._timeout.timeout = timeout
        self.executor.spin_once(timeout_sec=self._timeout)

    def spin_for(self, seconds: float) -> None:
        """Run callbacks as they become ready for ``seconds`` of wall time."""
        end = time.monotonic() + seconds
        while True:
            left = end - time.monotonic()
            if left <= 0.0:
                return
            self.spin_once(min(left, 0.01))

    def spin_until(self, condition: Callable[[], bool], timeout: float = 10.0) -> bool:
        """Spin until ``condition()`` holds (True) or ``timeout`` seconds passed (False)."""
        end = time.monotonic() + timeout
        while not condition():
            if time.monotonic() >= end:
                return False
            self.spin_once(0.005)
        return True

    # -- talking to the nodes ------------------------------------------------------------------
    def publisher(self, topic: str, msgtype: Any, qos: Any = None) -> Any:
        """Return the probe's publisher on ``topic`` (the table's QoS unless ``qos``)."""
        if topic not in self._publishers:
            from hydroservo_ros.nodes.common import qos_for
            self._publishers[topic] = self.probe.create_publisher(
                msgtype, topic, qos if qos is not None else qos_for(topic))
        return self._publishers[topic]

    def publish(self, topic: str, msg: Any, qos: Any = None) -> None:
        """Publish ``msg`` on ``topic`` from the probe."""
        self.publisher(topic, type(msg), qos).publish(msg)

    def collect(self, topic: str, msgtype: Any, qos: Any = None) -> list[Any]:
        """Return the list that gathers every message the probe receives on ``topic``."""
        if topic not in self._collected:
            from hydroservo_ros.nodes.common import qos_for
            received: list[Any] = []
            self.probe.create_subscription(
                msgtype, topic, received.append,
                qos if qos is not None else qos_for(topic, subscriber=True))
            self._collected[topic] = received
        return self._collected[topic]

    def wait_for_subscribers(self, topic: str, count: int = 1, timeout: float = 10.0) -> None:
        """Spin until ``topic`` has ``count`` subscriptions (discovery); fail otherwise."""
        ok = self.spin_until(lambda: self.probe.count_subscribers(topic) >= count, timeout)
        assert ok, f'no subscriber on {topic} after {timeout} s'

    def wait_for_publishers(self, topic: str, count: int = 1, timeout: float = 10.0) -> None:
        """Spin until ``topic`` has ``count`` publishers (discovery); fail otherwise."""
        ok = self.spin_until(lambda: self.probe.count_publishers(topic) >= count, timeout)
        assert ok, f'no publisher on {topic} after {timeout} s'

    def logs(self, *, name: str | None = None, severity: str | None = None,
             contains: str = '') -> list[str]:
        """Return the /rosout lines received so far (of ``name``, at least ``severity``)."""
        low = SEVERITY[severity] if severity else 0
        return [log.msg for log in self.rosout
                if (name is None or log.name == name) and log.level >= low
                and contains in log.msg]

    def wait_for_log(self, contains: str, *, name: str | None = None,
                     severity: str | None = None, timeout: float = 5.0) -> list[str]:
        """Spin until a /rosout line with ``contains`` arrived; return the matching lines."""
        self.spin_until(lambda: bool(self.logs(name=name, severity=severity,
                                               contains=contains)), timeout)
        return self.logs(name=name, severity=severity, contains=contains)

    def set_parameters(self, node: str, values: Mapping[str, Any],
                       timeout: float = 10.0) -> list[str]:
        """Set parameters of ``node`` through its service; return ros2 param set's answers.

        Each answer is ``'Set parameter successful'`` or ``'Setting parameter failed: ...'``,
        the text ``ros2 param set`` prints.
        """
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient
        client = self._param_clients.get(node)
        if client is None:   # rclpy 7.1 has no destroy(): one client per node, kept
            client = self._param_clients[node] = AsyncParameterClient(self.probe, node)
        assert self.spin_until(lambda: client.services_are_ready(), timeout), \
            f'parameter services of {node} not available'
        future = client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
        assert self.spin_until(future.done, timeout), 'set_parameters timed out'
        results = future.result().results
        return ['Set parameter successful' if r.successful
                else f'Setting parameter failed: {r.reason}' for r in results]

    def set_parameter(self, node: str, name: str, value: Any) -> str:
        """Set one parameter of ``node``; return the text ``ros2 param set`` prints."""
        return self.set_parameters(node, {name: value})[0]

    def close(self) -> None:
        """Destroy every node and shut the context down."""
        import rclpy
        self.executor.shutdown(timeout_sec=1.0)
        for node in self.nodes + [self.probe]:
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class NodeProcess:
    """A real process (console script or ``ros2 ...``) in its own session (process group).

    Args:
        argv: The command; a bare name is looked up next to the test's python (the venv's
            bin, where pip puts the package's console scripts and ``ros2``).
        log_dir: Where its combined stdout/stderr goes (``<name>.log``).
        env: Extra environment variables (the DDS environment of the test is inherited).
        cwd: Working directory.
    """

    def __init__(self, argv: Sequence[str], log_dir: Path, env: Mapping[str, str] | None = None,
                 cwd: Path | None = None) -> None:
        argv = list(argv)
        if os.sep not in argv[0] and (BIN / argv[0]).exists():
            argv[0] = str(BIN / argv[0])
        self.argv = argv
        log_dir.mkdir(parents=True, exist_ok=True)
        self.log_path = log_dir / f'{Path(argv[0]).name}-{uuid.uuid4().hex[:6]}.log'
        self._log = open(self.log_path, 'wb')
        full_env = dict(os.environ)
        full_env['PYTHONUNBUFFERED'] = '1'
        full_env['PYTHONFAULTHANDLER'] = '1'    # SIGABRT dumps every thread (dump_and_kill)
        full_env['RCUTILS_COLORIZED_OUTPUT'] = '0'
        full_env.update(env or {})
        self.proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=self._log,
                                     stderr=subprocess.STDOUT, cwd=cwd, env=full_env,
                                     start_new_session=True)

    @property
    def pid(self) -> int:
        """Return the process id (also its process group id)."""
        return self.proc.pid

    def output(self) -> str:
        """Return everything the process printed so far."""
        self._log.flush()
        return self.log_path.read_text(errors='replace')

    def wait_for_output(self, text: str, timeout: float = 20.0) -> bool:
        """Wait until ``text`` appears in the output (False on timeout or exit)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if text in self.output():
                return True
            if self.proc.poll() is not None:
                return text in self.output()
            time.sleep(0.05)
        return False

    def send_signal(self, signum: int = signal.SIGINT, group: bool = True) -> None:
        """Send ``signum`` to the process group (as Ctrl-C does), or to the process alone."""
        if self.proc.poll() is not None:
            return
        if group:
            os.killpg(self.proc.pid, signum)
        else:
            self.proc.send_signal(signum)

    def stop(self, signum: int = signal.SIGINT, timeout: float = 15.0) -> int:
        """Signal the process group, wait for the exit and return the exit code.

        A process still alive after ``timeout`` is killed (its group too) and the test gets
        -9 back, which no assertion accepts.
        """
        self.send_signal(signum)
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.dump_and_kill()
            return -9

    def dump_and_kill(self) -> None:
        """Kill a process that did not stop, after its Python stacks went to its log.

        SIGABRT makes faulthandler (PYTHONFAULTHANDLER, set for every process started here)
        print the traceback of each thread, which shows where a shutdown hung.
        """
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGABRT)
            try:
                self.proc.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                pass
        self.kill()

    def kill(self) -> None:
        """SIGKILL the whole process group and reap the process."""
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait(timeout=10)

    def close(self) -> None:
        """Kill the process if it still runs and close its log."""
        if self.proc.poll() is None:
            self.kill()
        self._log.close()


def run_ros2(args: Iterable[str], timeout: float = 30.0,
             **kwargs: Any) -> subprocess.CompletedProcess:
    """Run ``ros2 ARGS`` (the venv's ros2, no daemon where the verb takes it) and return it."""
    return subprocess.run([str(BIN / 'ros2'), *args], capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL, **kwargs)
