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

"""The ROS 2 command line against the installed package, on real ROS 2 Jazzy.

What a user types, checked on what the user sees: ``ros2 pkg executables``, ``ros2 run`` of
every node with its shipped parameter file(s), ``ros2 node list``, ``ros2 param
dump/get/set``, ``ros2 lifecycle`` on can_bridge, ``ros2 topic list/info/hz``, and Ctrl-C
(SIGINT to the process group, as a terminal sends it: ``ros2 run`` does not forward signals).

The six nodes are started once for the module as real processes in the test session's
private DDS domain (shared memory only, see conftest.py), and the tests run in file order, in
three phases. The full graph has five 1 kHz loops (plant_sim, the two controllers it drives,
reference, the recorder of every topic), and one such rclpy loop takes a good part of a core
(shared/ros2-jazzy-notes.md): on the 2 cores of the CI machine they starve every CLI call,
so the full graph runs only while it is needed:

1. fixture ``bench``: every node but plant_sim (no sensor stream, the controllers idle):
   node list, parameter dumps, ``ros2 param set``, the can_bridge lifecycle (which ends
   unconfigured, without topic endpoints);
2. fixture ``sim_bench``: plant_sim started too: its dump, topic names, types, endpoints and
   QoS of the whole graph;
3. the other 1 kHz loops stopped: ``ros2 topic hz`` of plant_sim, then SIGINT exit codes.

Independent CLI calls run concurrently (each is a Python process that spends most of its
time starting and discovering). Skipped only where ros2cli is absent (fixture ``ros2_cli``).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
import re
import subprocess
import time
from typing import Any, Callable

from hydroservo_ros import topics
from hydroservo_ros.model.measurement import AXES
from hydroservo_ros.params import flatten_mapping, iter_specs, read_ros_params
import pytest
from requires import requires
from ros_harness import NodeProcess, run_ros2
import yaml

pytestmark = [requires('rclpy'), pytest.mark.slow]


PACKAGE = 'hydroservo_ros'
NODES = ('plant_sim', 'reference', 'linear_controller', 'smc_controller', 'recorder',
         'can_bridge')
#: Nodes that run a 1 kHz loop besides plant_sim (stopped before the rate is measured).
LOADS = ('reference', 'linear_controller', 'smc_controller', 'recorder')
#: Topics of the graph that are not in the bench's table.
BUILTIN_TOPICS = {'/parameter_events', '/rosout', '/can_bridge/transition_event'}
#: Parameters every rclpy 7.1 node declares itself.
RCLPY_PARAMETERS = {'use_sim_time', 'start_type_description_service'}
#: Generous: six Python processes import numpy/scipy/numba and discover each other on 2 cores
#: shared with other work; a CLI call there can take 20 s (measured under a load of 15).
START_TIMEOUT = 120.0
CLI_TIMEOUT = 60.0


def node_classes(node: str) -> tuple[type, ...]:
    """Return the parameter dataclasses ``node`` declares (as tools/ros_param_table.py)."""
    from hydroservo_ros.can.bridge import BridgeParams
    from hydroservo_ros.control.linear import LinearParams
    from hydroservo_ros.control.smc import SmcParams
    from hydroservo_ros.model.parameters import BenchParams
    from hydroservo_ros.nodes import options
    return {
        'plant_sim': (options.PlantSimOptions, BenchParams),
        'reference': (options.ReferenceNodeParams,),
        'linear_controller': (options.ControllerNodeOptions, LinearParams),
        'smc_controller': (options.ControllerNodeOptions, SmcParams),
        'recorder': (options.RecorderParams,),
        'can_bridge': (BridgeParams, options.BridgeNodeOptions),
    }[node] + (options.spin_options_for(node),)   # every node: ParameterGroups adds them


#: Fast DDS' log line (on stdout) when a new participant finds a shared-memory port number
#: taken, by a CLI call started at the same moment or a killed process's leftover; it then
#: takes another port. Seen in CI-like runs ahead of "Set parameter successful": the answer is
#: judged without it.
SHM_PORT_NOISE = re.compile(r'^.*RTPS_TRANSPORT_SHM.*Failed init_port.*(?:\n|$)', re.MULTILINE)


def ros2(*args: str, timeout: float = CLI_TIMEOUT) -> subprocess.CompletedProcess:
    """Run ``ros2 ARGS``; a CLI call that hangs twice fails the test (TimeoutExpired).

    Every call here is idempotent and is repeated once (twice at most) when:

    - ros2param's 5 s for discovering the node's parameter services ran out, which a starved
      machine can exceed;
    - the call hung: ros2param 0.32 spins on the service's answer without a timeout
      (ros2/ros2cli#1159), so one request or answer lost while the CLI's fresh participant
      and the node are still matching each other blocks it for good (seen once in CI, with
      six CLI calls in flight on a loaded 1 kHz graph).
    """
    for attempt in range(2):
        try:
            result = run_ros2(args, timeout=timeout)
        except subprocess.TimeoutExpired:
            if attempt:
                raise
            continue
        if 'Wait for service timed out' not in result.stdout + result.stderr:
            break
    result.stdout = SHM_PORT_NOISE.sub('', result.stdout)
    result.stderr = SHM_PORT_NOISE.sub('', result.stderr)
    return result


def poll(check: Callable[[], Any], timeout: float, interval: float = 0.5) -> Any:
    """Call ``check()`` until it returns a true value or ``timeout`` passed; return the last."""
    end = time.monotonic() + timeout
    while True:
        value = check()
        if value or time.monotonic() >= end:
            return value
        time.sleep(interval)


def concurrently(checks: dict[str, Callable[[], Any]]) -> dict[str, Any]:
    """Run independent checks in threads; fail with every failed check's message."""
    with ThreadPoolExecutor(max_workers=6) as pool:
        futures = {name: pool.submit(check) for name, check in checks.items()}
    failed = {name: f.exception() for name, f in futures.items() if f.exception() is not None}
    for exc in failed.values():
        if not isinstance(exc, AssertionError):
            raise exc
    assert not failed, '\n'.join(f'{name}: {exc}' for name, exc in failed.items())
    return {name: f.result() for name, f in futures.items()}


class Bench:
    """The six nodes, each started with ``ros2 run`` and its shipped parameter file(s).

    Args:
        share: The installed share/hydroservo_ros directory.
        tmp: A directory of the test (logs, the recorder's bag, the can_bridge overlay).
    """

    def __init__(self, share: Path, tmp: Path) -> None:
        config = share / 'config'
        # python-can's in-process 'virtual' bus instead of the rig's socketcan: a second file
        # after the shipped one overrides it (a later value in the same can_bridge section).
        virtual = tmp / 'can_bridge_virtual.yaml'
        virtual.write_text('can_bridge:\n  ros__parameters:\n    interface: virtual\n'
                           '    channel: hydroservo_cli_test\n')
        self.files: dict[str, list[Path]] = {
            'plant_sim': [config / 'bench.yaml', config / 'plant_sim.yaml'],
            'can_bridge': [config / 'can_bridge.yaml', virtual],
        }
        # recorder.yaml leaves output unset so that -p works (README)
        self.overrides: dict[str, dict[str, Any]] = {'recorder': {'output': str(tmp / 'bag')}}
        for node in NODES:
            self.files.setdefault(node, [config / f'{node}.yaml'])
        self.log_dir = tmp / 'logs'
        self.procs: dict[str, NodeProcess] = {}
        self.exit_codes: dict[str, int] = {}

    def start(self, *nodes: str) -> None:
        """Start ``nodes`` with ``ros2 run`` and wait until ``ros2 node list`` shows them."""
        for node in nodes:
            self.procs[node] = NodeProcess(
                run_command(node, self.files[node], self.overrides.get(node, {})),
                log_dir=self.log_dir)
        wanted = {f'/{node}' for node in nodes}

        def all_listed() -> bool:
            self.check_running(*nodes)
            return wanted <= listed_nodes()
        # each call is a Python process of its own (about 1 s of CPU): poll gently
        assert poll(all_listed, START_TIMEOUT, interval=2.0), \
            f'not in ros2 node list: {sorted(wanted - listed_nodes())}'

    def expected_parameters(self, node: str) -> dict[str, Any]:
        """Return every parameter the node must have: files, then -p, else the defaults."""
        values = {name: default for cls in node_classes(node)
                  for name, _, _, default in iter_specs(cls)}
        for path in self.files[node]:
            values.update(flatten_mapping(read_ros_params(path, node)))
        values.update(self.overrides.get(node, {}))
        return values

    def check_running(self, *nodes: str) -> None:
        """Fail with the node's output if one of ``nodes`` (default: all started) exited."""
        for node in nodes or tuple(self.procs):
            proc = self.procs[node]
            assert proc.proc.poll() is None, \
                f'{node} exited with {proc.proc.returncode}:\n{proc.output()[-3000:]}'

    def stop(self, node: str) -> int:
        """SIGINT the node's process group (once) and return its exit code."""
        if node not in self.exit_codes:
            self.exit_codes[node] = self.procs[node].stop(timeout=30.0)
        return self.exit_codes[node]

    def close(self) -> None:
        """Kill whatever still runs."""
        for proc in self.procs.values():
            proc.close()


def run_command(node: str, files: list[Path], overrides: dict[str, Any]) -> list[str]:
    """Return ``ros2 run hydroservo_ros NODE --ros-args --params-file ... -p ...``."""
    argv = ['ros2', 'run', PACKAGE, node, '--ros-args']
    for path in files:
        argv += ['--params-file', str(path)]
    for name, value in overrides.items():
        argv += ['-p', f'{name}:={value}']
    return argv


def listed_nodes() -> set[str]:
    """Return the node names ``ros2 node list`` shows now."""
    return set(ros2('node', 'list').stdout.split())


@pytest.fixture(scope='module')
def share(ros2_cli: str, ros_package: str) -> Path:
    """Return the installed share directory of the package (found by ament, as ros2 does)."""
    return Path(ros_package) / 'share' / PACKAGE


@pytest.fixture(scope='module')
def bench(share: Path, tmp_path_factory: pytest.TempPathFactory) -> Any:
    """Yield the bench with every node but plant_sim running (phase 1)."""
    started = Bench(share, tmp_path_factory.mktemp('ros_cli'))
    try:
        started.start(*(node for node in NODES if node != 'plant_sim'))
        yield started
    finally:
        started.close()
        ros2('daemon', 'stop')   # the daemon of this session's domain (conftest does it again)


@pytest.fixture(scope='module')
def sim_bench(bench: Bench) -> Bench:
    """Return the bench with plant_sim started too (phase 2)."""
    bench.start('plant_sim')
    return bench


# --- phase 1: the package, every node but plant_sim -------------------------------------------

def test_pkg_executables_lists_the_six_nodes(ros2_cli: str, ros_package: str) -> None:
    # colcon installs every console script in lib/hydroservo_ros, the `hydroservo` command
    # too; a pip install gets the six node scripts and sim_graph (the composed graph) only
    extra = {'hydroservo'}
    assert 'sim_graph' in {entry.split()[-1] for entry in
                           ros2('pkg', 'executables', PACKAGE).stdout.splitlines() if entry}
    extra.add('sim_graph')
    result = ros2('pkg', 'executables', PACKAGE)
    assert result.returncode == 0, result.stderr
    listed = [line.split() for line in result.stdout.splitlines() if line.strip()]
    assert all(len(entry) == 2 and entry[0] == PACKAGE for entry in listed), listed
    names = {entry[1] for entry in listed}
    assert set(NODES) <= names <= set(NODES) | extra, sorted(names)
    full = ros2('pkg', 'executables', '--full-path', PACKAGE).stdout.split()
    assert sorted(full) == sorted(str(Path(ros_package) / 'lib' / PACKAGE / name)
                                  for name in names)


def test_ros2_run_starts_the_nodes(bench: Bench) -> None:
    # The fixture polled `ros2 node list` until the nodes appeared; they must still run.
    bench.check_running()
    assert {f'/{node}' for node in bench.procs} <= listed_nodes()


def dumped_parameters(node: str) -> dict[str, Any]:
    """Return ``ros2 param dump /node`` as dotted name -> value."""
    result = ros2('param', 'dump', f'/{node}', '--timeout', '30')
    assert result.returncode == 0 and result.stdout.strip(), (node, result.stderr)
    data = yaml.safe_load(result.stdout)
    return flatten_mapping(data[f'/{node}']['ros__parameters'])


def check_dump(bench: Bench, node: str, dumped: dict[str, Any]) -> int:
    """Check every parameter of the dump; return how many the shipped files set."""
    expected = bench.expected_parameters(node)
    assert set(dumped) == set(expected) | RCLPY_PARAMETERS, \
        (node, sorted(set(dumped) ^ (set(expected) | RCLPY_PARAMETERS)))
    # equal values and types: a YAML 1.0 must not arrive as an integer or a string
    wrong = {key: (dumped[key], value) for key, value in expected.items()
             if dumped[key] != value or type(dumped[key]) is not type(value)}
    assert not wrong, (node, wrong)
    keys = sum(len(flatten_mapping(read_ros_params(path, node)))
               for path in bench.files[node] if path.parent.name == 'config')
    print(f'{node}: {len(dumped)} parameters dumped, {keys} set by the shipped files')
    return keys


def test_param_dump_equals_the_parameter_files(bench: Bench) -> None:
    nodes = [node for node in NODES if node != 'plant_sim']   # plant_sim: phase 2
    dumps = concurrently({node: lambda node=node: dumped_parameters(node) for node in nodes})
    keys = sum(check_dump(bench, node, dumped) for node, dumped in dumps.items())
    print(f'{keys} keys of the shipped parameter files checked')


def param_get(node: str, name: str) -> str:
    """Return the value text of ``ros2 param get`` ("Double value is: 4.5" -> "4.5")."""
    result = ros2('param', 'get', f'/{node}', name)
    assert result.returncode == 0, result.stderr
    match = re.fullmatch(r'\w+ value is: (.*)', result.stdout.strip())
    assert match, (result.stdout, result.stderr)
    return match.group(1)


def param_set(node: str, name: str, value: str) -> tuple[str, str]:
    """Run ``ros2 param set``; return (stdout, stderr). It exits 0 even when refused."""
    result = ros2('param', 'set', f'/{node}', name, value)
    assert result.returncode == 0, result.stderr
    return result.stdout.strip(), result.stderr.strip()


def refused(out: str, err: str) -> bool:
    """Return whether ``ros2 param set`` reported a refusal (and nothing on stdout)."""
    return out == '' and err.startswith('Setting parameter failed: ')


def spec(cls: type, name: str) -> Any:
    """Return the ParamSpec of dotted parameter ``name`` of dataclass ``cls``."""
    return next(found for dotted, _, found, _ in iter_specs(cls) if dotted == name)


def test_param_set_from_the_cli(bench: Bench) -> None:
    from hydroservo_ros.control.smc import SmcParams
    smc = bench.expected_parameters('smc_controller')
    linear = bench.expected_parameters('linear_controller')

    def good_value() -> None:
        assert smc['kp'] != 5.5
        out, err = param_set('smc_controller', 'kp', '5.5')
        assert out == 'Set parameter successful', (out, err)
        assert param_get('smc_controller', 'kp') == '5.5'

    def out_of_range() -> None:
        ks = spec(SmcParams, 'ks')
        out, err = param_set('smc_controller', 'ks', '-1.0')
        assert refused(out, err) and 'ks' in err, (out, err)
        # rclpy's range check: "Parameter ks out of range Min: 0.0, Max: ..., value: -1.0"
        match = re.search(r'Min: (\S+), Max: (\S+), value', err)
        assert match, err
        assert (float(match.group(1)), float(match.group(2))) == (ks.low, ks.high), err
        assert float(param_get('smc_controller', 'ks')) == smc['ks']

    def integer_for_double() -> None:
        out, err = param_set('linear_controller', 'kp', '5')
        assert refused(out, err) and 'Wrong parameter type' in err, (out, err)
        assert float(param_get('linear_controller', 'kp')) == linear['kp']
        out, err = param_set('linear_controller', 'kp', '5.0')
        assert out == 'Set parameter successful', (out, err)
        assert param_get('linear_controller', 'kp') == '5.0'

    def cross_field() -> None:
        out, err = param_set('smc_controller', 'area_rod', repr(smc['area_bottom'] * 1.5))
        assert refused(out, err), (out, err)
        assert 'area_rod' in err and 'area_bottom' in err, err
        assert float(param_get('smc_controller', 'area_rod')) == smc['area_rod']

    def read_only() -> None:
        out, err = param_set('smc_controller', 'axis', 'traction')
        assert refused(out, err) and 'axis' in err, (out, err)

    def choices() -> None:
        out, err = param_set('reference', 'profile.kind', 'square')
        assert refused(out, err) and 'profile.kind' in err, (out, err)
        out, err = param_set('reference', 'profile.kind', 'step')
        assert out == 'Set parameter successful', (out, err)

    concurrently({f.__name__: f for f in (good_value, out_of_range, integer_for_double,
                                          cross_field, read_only, choices)})
    bench.check_running('smc_controller', 'linear_controller', 'reference')


def lifecycle_state() -> str:
    """Return the state ``ros2 lifecycle get /can_bridge`` prints ("inactive [2]": inactive)."""
    result = ros2('lifecycle', 'get', '/can_bridge')
    assert result.returncode == 0 and result.stdout.strip(), (result.stdout, result.stderr)
    return result.stdout.split()[0]


def lifecycle_set(transition: str) -> None:
    """Run ``ros2 lifecycle set /can_bridge TRANSITION`` and check it reports success."""
    result = ros2('lifecycle', 'set', '/can_bridge', transition)
    assert result.returncode == 0, (transition, result.stdout, result.stderr)
    assert result.stdout.strip() == 'Transitioning successful', \
        (transition, result.stdout, result.stderr)


def publishers_of(node: str) -> set[str]:
    """Return the topics ``ros2 node info`` lists as the node's publishers."""
    text = ros2('node', 'info', f'/{node}').stdout
    block = text.split('Publishers:')[-1].split('Service Servers:')[0]
    return set(re.findall(r'^\s+(/\S+): ', block, re.MULTILINE))


def test_lifecycle_transitions_from_the_cli(bench: Bench) -> None:
    sensors = set(topics.sensor_topics(AXES))

    def state_is(state: str) -> Callable[[], None]:
        def check() -> None:
            assert lifecycle_state() == state
        return check

    def sensor_publishers(present: bool) -> Callable[[], None]:
        def seen() -> bool:
            published = publishers_of('can_bridge')
            return sensors <= published if present else not sensors & published

        def check() -> None:
            # configure creates the simulator's sensor publishers, cleanup destroys them
            assert poll(seen, 30.0, interval=1.0), publishers_of('can_bridge')
        return check

    def channel_refused() -> None:
        # the bus parameters take effect at configure: refused while configured
        out, err = param_set('can_bridge', 'channel', 'other')
        assert refused(out, err), (out, err)

    assert lifecycle_state() == 'unconfigured'
    lifecycle_set('configure')
    concurrently({'get': state_is('inactive'), 'node info': sensor_publishers(True)})
    lifecycle_set('activate')
    concurrently({'get': state_is('active'), 'param set': channel_refused})
    lifecycle_set('deactivate')
    lifecycle_set('cleanup')   # only possible from inactive
    concurrently({'get': state_is('unconfigured'), 'node info': sensor_publishers(False)})
    bench.check_running('can_bridge')


# --- phase 2: plant_sim too ---------------------------------------------------------------------

def test_ros2_run_starts_plant_sim_with_its_two_files(sim_bench: Bench) -> None:
    sim_bench.check_running()
    check_dump(sim_bench, 'plant_sim', dumped_parameters('plant_sim'))


def test_topic_list_shows_the_table_types(sim_bench: Bench) -> None:
    table = topics.all_topics(AXES)

    def listed() -> dict[str, str]:
        result = ros2('topic', 'list', '-t')
        return dict(re.findall(r'^(\S+) \[(\S+)\]$', result.stdout, re.MULTILINE))
    seen = poll(lambda: (lambda got: got if set(table) <= set(got) else None)(listed()), 30.0)
    assert seen, f'missing from ros2 topic list: {sorted(set(table) - set(listed()))}'
    assert {topic: seen[topic] for topic in table} == table
    assert set(seen) - set(table) <= BUILTIN_TOPICS, sorted(set(seen) - set(table))


def expected_endpoints() -> dict[str, dict[str, set[str]]]:
    """Return topic -> {endpoint type: node names} of the README's node table.

    The controllers and reference serve their default axis (compression); the recorder
    subscribes to every topic of the table for both axes; can_bridge is unconfigured and has
    no endpoint.
    """
    controllers = {'linear_controller', 'smc_controller'}
    out: dict[str, dict[str, set[str]]] = {}
    for topic in topics.sensor_topics(AXES):
        subs = {'recorder'}
        if topic.startswith('/compression/') or topic == topics.PUMP_PRESSURE:
            subs |= controllers
        if topic == topics.position('compression'):
            subs.add('reference')
        out[topic] = {'PUBLISHER': {'plant_sim'}, 'SUBSCRIPTION': subs}
    out[topics.reference('compression')] = {
        'PUBLISHER': {'reference'}, 'SUBSCRIPTION': controllers | {'recorder'}}
    out[topics.valve_cmd('compression')] = {
        'PUBLISHER': controllers, 'SUBSCRIPTION': {'plant_sim', 'recorder'}}
    out[topics.valve_cmd('traction')] = {
        'PUBLISHER': set(), 'SUBSCRIPTION': {'plant_sim', 'recorder'}}
    return out


def parse_topic_info(text: str) -> tuple[str, list[dict[str, str]]]:
    """Return the type and the endpoints (dicts of "Key: value" lines) of topic info -v."""
    head, *blocks = re.split(r'\n(?=Node name: )', text)
    match = re.search(r'^Type: (\S+)', head, re.MULTILINE)
    endpoints = [dict(re.findall(r'^\s*([^:\n]+): (.*)$', block, re.MULTILINE))
                 for block in blocks]
    return (match.group(1) if match else ''), endpoints


def topic_endpoints(topic: str, want: dict[str, set[str]]) -> tuple[bool, str]:
    """Run ``ros2 topic info -v``; return (the endpoints are ``want``, the output)."""
    result = ros2('topic', 'info', '-v', topic)
    _, endpoints = parse_topic_info(result.stdout)
    seen = {kind: {e.get('Node name') for e in endpoints if e.get('Endpoint type') == kind}
            for kind in want}
    return seen == want, result.stdout + result.stderr


def check_topic_qos(topic: str, text: str) -> None:
    """Check the type and QoS of every endpoint of ``ros2 topic info -v`` (README).

    Sensor topics, references and valve commands: best effort, volatile on both ends;
    /diagnostics: reliable, volatile. DDS discovery does not carry the history depth (shown
    as UNKNOWN); the in-process node tests check the depth on the endpoints themselves.
    """
    msg_type, endpoints = parse_topic_info(text)
    assert msg_type == topics.all_topics(AXES)[topic], (topic, text)
    sensor = (topic in topics.sensor_topics(AXES) or topic in map(topics.reference, AXES)
              or topic in map(topics.valve_cmd, AXES))
    for endpoint in endpoints:
        where = (topic, endpoint['Node name'], endpoint['Endpoint type'])
        assert endpoint['Topic type'] == msg_type, where
        assert endpoint['Reliability'] == ('BEST_EFFORT' if sensor else 'RELIABLE'), where
        assert endpoint['Durability'] == 'VOLATILE', where


@pytest.mark.extended     # the endpoints and QoS: test_node_*.py check them through rclpy
def test_topic_info_shows_endpoints_types_and_qos(sim_bench: Bench) -> None:
    sim_bench.check_running()
    want = expected_endpoints()

    def check(topic: str) -> None:
        # endpoints are discovered one by one: poll until the README's set is there
        ok, text = poll(lambda: (lambda r: r if r[0] else None)(
            topic_endpoints(topic, want[topic])), 30.0, interval=1.0) \
            or topic_endpoints(topic, want[topic])
        assert ok, f'want {want[topic]}, ros2 topic info -v says:\n{text}'
        check_topic_qos(topic, text)
    concurrently({topic: lambda topic=topic: check(topic) for topic in want})


# --- phase 3: the simulator's rate, Ctrl-C ---------------------------------------------------

@pytest.mark.realtime     # a rate: ros2 topic hz counts what a starved machine delivers
def test_topic_hz_of_the_simulated_position(sim_bench: Bench, processes: Any) -> None:
    # Only plant_sim and the idle can_bridge left: the measured rate is then the simulator's,
    # not that of the other 1 kHz loops competing for the 2 cores.
    for node in LOADS:
        sim_bench.stop(node)
    sim_bench.check_running('plant_sim')
    topic = topics.position('compression')
    hz = processes(['ros2', 'topic', 'hz', '--window', '1000', topic])
    # ros2 topic hz reports once a second
    assert hz.wait_for_output('average rate:', timeout=CLI_TIMEOUT), hz.output()
    time.sleep(3.0)
    hz.stop()   # ros2cli exits 2 (SIGINT) on Ctrl-C: not the node's exit code
    rates = [float(x) for x in re.findall(r'average rate: ([\d.]+)', hz.output())]
    assert len(rates) >= 2, hz.output()
    # The newest report: the mean interval of the last 1000 messages (about the last second).
    rate = rates[-1]
    print(f'ros2 topic hz {topic}: {rate:.1f} Hz (reports: {rates})')
    # Configured for 1 kHz (bench.yaml simulation.sensor_rate). ros2 topic hz counts what its
    # best-effort subscription receives; after a late tick plant_sim integrates the lag and
    # publishes only the newest sample. So on a starved machine the count falls short: with
    # a load average of 15-20 on the 2 cores (other test sessions) 110-210 Hz were measured,
    # while an unloaded machine gives about 1000. Hence only a loose lower bound, far above
    # what a stalled timer or the 1 Hz diagnostics rate would give; the upper bound catches
    # publishing more than one sample per period (e.g. one per integration substep).
    assert 50.0 <= rate <= 1050.0, rates
    sim_bench.check_running('plant_sim')


@pytest.mark.parametrize('node', NODES)
def test_sigint_to_the_group_exits_0_without_traceback(sim_bench: Bench, node: str) -> None:
    code = sim_bench.stop(node)
    output = sim_bench.procs[node].output()
    assert code == 0, (code, output[-3000:])
    assert 'Traceback' not in output, output[-3000:]
    if node == 'recorder':   # Ctrl-C closes the bag (README): rosbag2 metadata written
        bag = Path(sim_bench.overrides['recorder']['output'])
        assert (bag / 'metadata.yaml').is_file(), sorted(bag.glob('*'))
