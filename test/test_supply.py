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

"""The pump-and-relief supply: its curve, its solve, and the plant paths that use it.

The plant paths: the compiled closed loop, the Python loop, both axes on one pump.
"""

import dataclasses

from hydroservo_ros.control.registry import make_controller
from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.experiment.runner import run_axis
from hydroservo_ros.model import layout as L
from hydroservo_ros.model.parameters import BenchParams, load_bench
from hydroservo_ros.model.plant import AxisPlant, BenchPlant
from hydroservo_ros.model.supply import delivered_flow, pump_curve, solve_supply
from hydroservo_ros.model.valve import opening
from hydroservo_ros.params import ParameterError, to_commented_yaml
import numpy as np
from numpy.testing import assert_allclose
import pytest

#: 27 L/min pump, 15 bar override over the relief at full pump flow.
SAG = {'model': 'pump_relief', 'pump_flow': 4.5e-4, 'relief_conductance': 3e-10,
       'pump_leakage': 1e-11}


def sagging(bench: BenchParams = BenchParams(), **kw) -> BenchParams:
    return dataclasses.replace(bench, supply=dataclasses.replace(bench.supply, **{**SAG, **kw}))


def test_default_is_the_constant_supply():
    bench = BenchParams()
    p = L.pack_axis(bench, 'compression')
    assert bench.supply.model == 'constant' and p[L.SUPPLY_MODEL] == 0.0
    plant = AxisPlant(bench, 'compression')
    plant.advance(1e-3, 0.8)
    assert plant.params[L.P_SUPPLY] == bench.supply.supply_pressure


def test_curve_falls_with_flow_from_the_no_flow_pressure():
    bench = sagging()
    s = bench.supply
    p = L.pack_axis(bench, 'compression')
    crack = s.supply_pressure - s.pump_flow / s.relief_conductance
    assert s.cracking_pressure == pytest.approx(crack)
    assert pump_curve(p, 0.0) == pytest.approx(s.supply_pressure)
    assert pump_curve(p, s.pump_flow) == pytest.approx(crack)
    assert pump_curve(p, 0.5 * s.pump_flow) == pytest.approx(s.supply_pressure - 7.5e5)
    # Beyond the pump's delivery the pressure falls through the pump's leakage.
    assert pump_curve(p, s.pump_flow + 1e-5) == pytest.approx(crack - 1e-5 / s.pump_leakage)


@pytest.mark.parametrize('pump_flow', [5e-4, 5e-5])  # relief open / pump-limited
def test_solve_meets_an_independent_root_of_orifice_and_curve(pump_flow):
    """P_s = curve(K g root(P_s - P1)): a brentq root, the orifice law written out here."""
    from scipy.optimize import brentq
    bench = sagging(pump_flow=pump_flow, relief_conductance=pump_flow / 1.5e6)
    p = L.pack_axis(bench, 'compression')
    state = np.array([0.2, 0.0, 4.0e6, 3.0e6])
    u = 0.7
    k = p[L.KQ1P] * opening(u)
    s = bench.supply

    def curve(q):
        crack = s.cracking_pressure
        if q <= s.pump_flow:
            return crack + (s.pump_flow - q) / s.relief_conductance
        return crack - (q - s.pump_flow) / s.pump_leakage

    delta = bench.compression.valve.laminar_dp

    def flow(ps):
        dp = ps - state[2]
        return k * dp / (dp * dp + delta * delta) ** 0.25

    truth = brentq(lambda ps: ps - curve(flow(ps)), state[2], s.supply_pressure, xtol=1e-6)
    ps = solve_supply(p, state, u, p, state, u, 0.0)
    assert_allclose(ps, truth, rtol=1e-10)
    assert ps < s.supply_pressure - 1e5  # it does sag
    q = delivered_flow(p, state, u, opening(u), ps)
    assert (q > pump_flow) == (pump_flow == 5e-5)


def test_two_axes_draw_from_one_pump():
    bench = sagging()
    plant = BenchPlant(bench)
    plant.step(1e-3, {'compression': 0.8})
    one = plant.measure()['compression'].pressure_pump
    plant.reset()
    plant.step(1e-3, {'compression': 0.8, 'traction': 0.8})
    both = plant.measure()
    assert both['compression'].pressure_pump == both['traction'].pressure_pump
    assert both['compression'].pressure_pump < one - 1e5 < bench.supply.supply_pressure


def test_compiled_and_python_loops_agree_and_the_sensor_reads_the_sag():
    bench = sagging()
    profile = ProfileParams(kind='excite', excite_duration=1.0, start_delay=0.05, offset=0.2)
    rec = {fp: run_axis(bench, 'compression', make_controller('linear', BenchParams(),
                                                              'compression'),
                        profile, 0.5, force_python=fp) for fp in (False, True)}
    assert_allclose(rec[True].state, rec[False].state, rtol=1e-9, atol=1e-12)
    assert_allclose(rec[True].measurement, rec[False].measurement, rtol=1e-9, atol=1e-9)
    pump = rec[False].measurement[:, L.M_PUMP]
    assert pump.min() < bench.supply.supply_pressure - 2e5
    assert pump.max() <= bench.supply.supply_pressure * (1.0 + 1e-12)
    # Sample k + 1 reads the supply of period k: curve(delivered flow at state k, command k).
    p = L.pack_axis(bench, 'compression')
    st, cmd = rec[False].state, rec[False].command
    for k in range(100, st.shape[0] - 1, 97):
        ps = pump[k + 1]
        u = min(max(cmd[k], -p[L.XV_MAX]), p[L.XV_MAX])
        assert_allclose(ps, pump_curve(p, delivered_flow(p, st[k], u, opening(u), ps)),
                        rtol=1e-9)


def test_bench_file_round_trip_and_range_errors(tmp_path):
    bench = sagging()
    path = tmp_path / 'bench.yaml'
    path.write_text(to_commented_yaml(bench, 'plant_sim'))
    assert load_bench(path) == bench
    path.write_text(to_commented_yaml(sagging(relief_conductance=1e-11), 'plant_sim'))
    with pytest.raises(ParameterError, match='relief cracking pressure'):
        load_bench(path)


def test_plant_sim_publishes_the_sagging_pump_pressure(ros, tmp_path):
    """plant_sim (lockstep) on a pump_relief bench file: /pump/pressure is the plant's P_s."""
    pytest.importorskip('rclpy')
    from hydroservo_ros import topics
    from hydroservo_ros.nodes.plant_sim import PlantSimNode
    from node_checks import CONFIG, valve_command
    from sensor_msgs.msg import FluidPressure, JointState
    bench = sagging()
    path = tmp_path / 'bench.yaml'
    path.write_text(to_commented_yaml(bench, 'plant_sim'))
    pump = ros.collect(topics.PUMP_PRESSURE, FluidPressure)
    positions = ros.collect(topics.position('compression'), JointState)
    ros.start(PlantSimNode, path, CONFIG / 'plant_sim.yaml', clock_mode='lockstep',
              lockstep_axes='compression', lockstep_timeout=5.0)
    writer = ros.publisher(topics.valve_cmd('compression'), JointState)
    assert ros.spin_until(lambda: writer.get_subscription_count() >= 1, timeout=30.0)
    assert ros.spin_until(lambda: len(positions) >= 1, timeout=10.0)
    plant = BenchPlant(bench)
    expected = {0: plant.measure()['compression'].pressure_pump}
    for k in range(10):
        count = len(pump)
        writer.publish(valve_command('compression', 0.8, k * 1_000_000))
        plant.step(1e-3, {'compression': 0.8})
        expected[(k + 1) * 1_000_000] = plant.measure()['compression'].pressure_pump
        assert ros.spin_until(lambda: any(
            m.header.stamp.nanosec == (k + 1) * 1_000_000 for m in pump[count:]), 10.0)
    got = {m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec: m.fluid_pressure
           for m in pump}
    assert got == pytest.approx(expected, rel=1e-12)
    assert expected[10_000_000] < bench.supply.supply_pressure - 1e5  # it sagged
