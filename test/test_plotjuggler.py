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

"""config/plotjuggler/bench.xml: it parses, names only the topic table, and is installed.

PlotJuggler names a JointState curve ``<topic>/<joint>/<field>`` (its JointState parser;
the bench's joint is the axis) and any other message's ``<topic>/<field>/<subfield>``; a
custom series (``customMathEquations``) is named by its snippet and computed from sources.
"""

from pathlib import Path
import runpy
from unittest import mock
import xml.etree.ElementTree as ElementTree

from hydroservo_ros import topics
from hydroservo_ros.model.measurement import AXES

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = ROOT / 'config' / 'plotjuggler' / 'bench.xml'
JOINT_FIELDS = ('position', 'velocity', 'effort')


def field_error(curve: str) -> str:
    """Return why ``curve`` is no topic and field of the topic table ('' if it is one)."""
    from rosbags.typesys import get_typestore, Stores
    table = topics.all_topics(AXES)
    topic = max((t for t in table if curve.startswith(t + '/')), key=len, default=None)
    if topic is None:
        return f'{curve}: no topic of the table'
    path = curve[len(topic) + 1:].split('/')
    if table[topic] == topics.JOINT_STATE:
        axis = topic.split('/')[1]
        ok = len(path) == 2 and path[0] == axis and path[1] in JOINT_FIELDS
        return '' if ok else f'{curve}: not <topic>/{axis}/<{"|".join(JOINT_FIELDS)}>'
    typestore = get_typestore(Stores.ROS2_JAZZY)
    kind = table[topic]
    for name in path:
        fields = dict(typestore.fielddefs[kind][1])
        if name not in fields:
            return f'{curve}: {kind} has no field {name}'
        node, kind = fields[name]
        if node.name != 'NAME':
            kind = None      # a base type: the path must end here
    return '' if kind is None else f'{curve}: {path[-1]} is a message, not a number'


def _layout():
    root = ElementTree.parse(LAYOUT).getroot()
    snippets = {s.get('name'): s for s in root.iter('snippet')}
    curves = [c.get('name') for c in root.iter('curve')]
    return root, snippets, curves


def test_field_error_tells_table_curves_from_others():
    assert field_error('/compression/position/compression/position') == ''
    assert field_error('/pump/pressure/fluid_pressure') == ''
    assert field_error('/traction/load_cell/wrench/force/z') == ''
    assert 'no topic' in field_error('/compression/speed/x')
    assert 'not <topic>/compression' in field_error('/compression/position/traction/position')
    assert 'no field' in field_error('/pump/pressure/pressure')
    assert 'not a number' in field_error('/traction/load_cell/wrench/force')


def test_every_curve_is_a_topic_and_field_of_the_table():
    root, snippets, curves = _layout()
    sources = [s.findtext('linked_source') for s in snippets.values()]
    sources += [v.text for s in snippets.values() for v in s.find('additional_sources')]
    errors = [field_error(c) for c in curves if c not in snippets]
    errors += [field_error(s) for s in sources]
    assert curves and not [e for e in errors if e], errors
    loader = next(p for p in root.iter('plugin') if p.get('ID') == 'DataLoad ROS2 bags')
    assert loader.find('use_header_stamp').get('value') == 'true'
    selected = loader.find('selected_topics').get('value').split(';')
    assert set(selected) <= set(topics.all_topics(AXES)), selected


def test_it_shows_what_a_run_is_judged_by():
    _, snippets, curves = _layout()
    for axis in AXES:
        wanted = {f'{topics.reference(axis)}/{axis}/position',
                  f'{topics.position(axis)}/{axis}/position',
                  f'{topics.valve_cmd(axis)}/{axis}/effort',
                  f'{topics.pressure_bottom(axis)}/fluid_pressure',
                  f'{topics.pressure_rod(axis)}/fluid_pressure',
                  f'{topics.PUMP_PRESSURE}/fluid_pressure',
                  f'{topics.load_cell(axis)}/wrench/force/z'}
        assert wanted <= set(curves), wanted - set(curves)
        error = snippets[f'{axis} error']           # reference - position, plotted
        assert f'{axis} error' in curves
        assert error.findtext('function').strip() == 'return value - v1'
        assert error.findtext('linked_source') == f'{topics.reference(axis)}/{axis}/position'
        assert error.find('additional_sources').findtext('v1') == \
            f'{topics.position(axis)}/{axis}/position'


def test_setup_installs_it_to_share(monkeypatch):
    monkeypatch.chdir(ROOT)           # setup.py globs relative to the source tree
    captured = {}
    with mock.patch('setuptools.setup', side_effect=lambda **kw: captured.update(kw)), \
            mock.patch('sys.argv', ['setup.py', 'bdist_wheel']):
        runpy.run_path(str(ROOT / 'setup.py'), run_name='__main__')
    installed = dict(captured['data_files'])
    assert 'config/plotjuggler/bench.xml' in installed['share/hydroservo_ros/config/plotjuggler']


def test_documented():
    text = ' '.join((ROOT / 'docs' / 'ros.md').read_text().split())
    assert ('plotjuggler -d BAG -l $(ros2 pkg prefix hydroservo_ros)/share/hydroservo_ros/'
            'config/plotjuggler/bench.xml') in text
