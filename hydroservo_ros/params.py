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

"""Validated parameter dataclasses and ROS parameter files.

Every tunable of the package (bench model, controllers, bridge) is a field of a frozen
dataclass declared with :func:`param`, which records its unit, its source (a paper equation or
"assumed"), a description and its allowed range. One description serves three users: the YAML
loader here, the ROS nodes (which turn it into ``ParameterDescriptor`` objects) and the docs.

ROS parameter files look like ``node_name: {ros__parameters: {...}}``; nested maps become
dotted names (``compression.cylinder.bore``), exactly as ``ros2 run --params-file`` reads them.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
import re
import textwrap
import typing
from typing import Any, Callable, Iterator, Mapping, TypeVar

import yaml

T = TypeVar('T')


class ParameterError(ValueError):
    """A parameter is missing, unknown, of the wrong type or outside its allowed range."""


@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """Metadata of one parameter.

    Attributes:
        unit: SI unit, '' for dimensionless, '-' for enumerations and flags.
        source: Where the value comes from (paper equation, datasheet or 'assumed').
        description: One line for users.
        low: Smallest allowed value (inclusive) for numbers, None if unbounded.
        high: Largest allowed value (inclusive) for numbers, None if unbounded.
        choices: Allowed values for strings.
        check: For strings of a form of their own (a CPU list, which may also come as an
            int): ``check(value, label)`` returns the string to use, or raises ValueError
            naming ``label`` and what is allowed. Its ROS parameter is dynamically typed.
        allowed: What ``check`` allows, for users (the parameter table, the descriptor).
    """

    unit: str
    source: str
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] | None = None
    check: Callable[[Any, str], Any] | None = None
    allowed: str = ''

    def range_text(self) -> str:
        """Human-readable allowed range."""
        if self.allowed:
            return self.allowed
        if self.choices is not None:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        low = '-inf' if self.low is None else f'{self.low:g}'
        high = 'inf' if self.high is None else f'{self.high:g}'
        return f'[{low}, {high}]' + (f' {self.unit}' if self.unit not in ('', '-') else '')


def param(default: Any, unit: str, source: str, description: str, *,
          low: float | None = None, high: float | None = None,
          choices: tuple[str, ...] | None = None,
          check: Callable[[Any, str], Any] | None = None, allowed: str = '') -> Any:
    """Declare a dataclass field with its :class:`ParamSpec`."""
    spec = ParamSpec(unit, source, description, low, high, choices, check, allowed)
    return dataclasses.field(default=default, metadata={'spec': spec})


def spec_of(cls: type, name: str) -> ParamSpec | None:
    """Return the spec of field ``name`` of dataclass ``cls`` (None for nested groups)."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            return f.metadata.get('spec')
    raise KeyError(name)


def _field_types(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def check_value(name: str, value: Any, kind: Any, spec: ParamSpec) -> Any:
    """Check one value against its type and spec; return it converted (int -> float).

    Raises:
        ParameterError: naming the parameter, its value and the allowed range.
    """
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            hint = ''
            if isinstance(value, str) and rcl_scalar(value) != value:
                hint = ' (a quoted number is a string: write it without quotes)'
            raise ParameterError(
                f'parameter {name} = {value!r} is a {type(value).__name__}, expected a number '
                f'in {spec.range_text()}{hint}')
        value = float(value)
        if not math.isfinite(value):
            raise ParameterError(f'parameter {name} = {value!r} is not finite; allowed range '
                                 f'{spec.range_text()}')
    elif kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(f'parameter {name} = {value!r} is not an integer; allowed '
                                 f'range {spec.range_text()}')
    elif kind is bool:
        if not isinstance(value, bool):
            raise ParameterError(f'parameter {name} = {value!r} is not true/false')
        return value
    elif kind is str and spec.check is not None:
        try:
            return spec.check(value, f'parameter {name} = {value!r}')
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
    elif kind is str:
        if not isinstance(value, str):
            raise ParameterError(f'parameter {name} = {value!r} is not a string')
        if spec.choices is not None and value not in spec.choices:
            raise ParameterError(f'parameter {name} = {value!r} not allowed; allowed values: '
                                 f'{spec.range_text()}')
        return value
    if (spec.low is not None and value < spec.low) or (spec.high is not None
                                                       and value > spec.high):
        raise ParameterError(f'parameter {name} = {value!r} outside allowed range '
                             f'{spec.range_text()}')
    return value


def from_mapping(cls: type[T], data: Mapping[str, Any] | None, prefix: str = '') -> T:
    """Build dataclass ``cls`` from a nested mapping, validating every value.

    Missing keys take their defaults; unknown keys are rejected (they are typos).

    Raises:
        ParameterError: for unknown keys, wrong types or values out of range.
    """
    data = dict(data or {})
    types = _field_types(cls)
    kwargs: dict[str, Any] = {}
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ParameterError(f'unknown parameter(s) {", ".join(prefix + u for u in unknown)}; '
                             f'known under {prefix or "top level"}: {", ".join(sorted(names))}')
    for f in dataclasses.fields(cls):
        full = prefix + f.name
        kind = types[f.name]
        if dataclasses.is_dataclass(kind):
            sub = data.get(f.name)
            if sub is not None and not isinstance(sub, Mapping):
                raise ParameterError(f'parameter group {full} must be a mapping, got {sub!r}')
            default = (f.default_factory() if f.default_factory is not dataclasses.MISSING
                       else f.default)
            base = flatten(default) if default is not dataclasses.MISSING else {}
            merged = _unflatten({**base, **flatten_mapping(sub or {})})
            kwargs[f.name] = from_mapping(kind, merged, full + '.')
        elif f.name in data:
            kwargs[f.name] = check_value(full, data[f.name], kind, f.metadata['spec'])
    obj = cls(**kwargs)
    validate = getattr(obj, 'validate', None)
    if validate is not None:
        validate(prefix)
    return obj


def flatten(obj: Any, prefix: str = '') -> dict[str, Any]:
    """Flatten a parameter dataclass to dotted names, as ROS declares them."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            out.update(flatten(value, prefix + f.name + '.'))
        else:
            out[prefix + f.name] = value
    return out


def flatten_mapping(data: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Flatten a nested mapping to dotted names."""
    out: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, Mapping):
            out.update(flatten_mapping(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def _unflatten(flat: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in flat.items():
        node = out
        parts = key.split('.')
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return out


def from_flat(cls: type[T], flat: Mapping[str, Any]) -> T:
    """Build dataclass ``cls`` from dotted names (ROS parameters of a node)."""
    return from_mapping(cls, _unflatten(flat))


def iter_specs(cls: type, prefix: str = '') -> Iterator[tuple[str, Any, ParamSpec, Any]]:
    """Yield ``(dotted_name, type, spec, default)`` for every leaf parameter of ``cls``."""
    types = _field_types(cls)
    default_obj = cls()
    for f in dataclasses.fields(cls):
        kind = types[f.name]
        if dataclasses.is_dataclass(kind):
            sub_default = getattr(default_obj, f.name)
            for name, k, spec, _ in iter_specs(kind, prefix + f.name + '.'):
                yield name, k, spec, flatten(sub_default)[name[len(prefix + f.name) + 1:]]
        else:
            yield prefix + f.name, kind, f.metadata['spec'], getattr(default_obj, f.name)


#: Plain scalars rcl's parameter parser reads as bools (rcl_yaml_param_parser, get_value).
_RCL_TRUE = frozenset('Y y yes Yes YES true True TRUE on On ON'.split())
_RCL_FALSE = frozenset('N n no No NO false False FALSE off Off OFF'.split())
#: strtol(value, 0): decimal, octal (leading 0) or hexadecimal (0x), with a sign.
_RCL_INT = re.compile(r'[+-]?(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)')
#: strtod's decimal form and its inf / nan words, and YAML's .inf / .nan.
_RCL_FLOAT = re.compile(r'[+-]?((\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|inf(inity)?|nan)',
                        re.IGNORECASE)
_RCL_YAML_FLOAT = {'.nan': math.nan, '.NaN': math.nan, '.NAN': math.nan}
_RCL_YAML_FLOAT.update({f'{sign}.{word}': (-math.inf if sign == '-' else math.inf)
                        for sign in ('', '+', '-') for word in ('inf', 'Inf', 'INF')})


def rcl_scalar(text: str) -> Any:
    """Return the value of a plain YAML scalar as rcl's parameter parser reads it.

    rcl does not follow YAML 1.1 as PyYAML does: ``1.2e9`` is a float and ``null`` a
    string. In its order: a bool, an int (``strtol``, base 0), a float (``strtod``), else
    the string itself. None for an empty scalar (rcl refuses it: "No value").
    """
    if text == '':
        return None
    if text in _RCL_TRUE or text in _RCL_FALSE:
        return text in _RCL_TRUE
    if _RCL_INT.fullmatch(text):
        body = text.lstrip('+-')
        base = 16 if body[:2] in ('0x', '0X') else 8 if body.startswith('0') else 10
        value = -int(body, base) if text.startswith('-') else int(body, base)
        if -2 ** 63 <= value < 2 ** 63:
            return value          # out of int64 range strtol fails and strtod takes it
    if text in _RCL_YAML_FLOAT:
        return _RCL_YAML_FLOAT[text]
    if _RCL_FLOAT.fullmatch(text):
        return float(text)
    return text


def _rcl_value(node: yaml.Node) -> Any:
    if isinstance(node, yaml.MappingNode):
        return {_rcl_value(key): _rcl_value(value) for key, value in node.value}
    if isinstance(node, yaml.SequenceNode):
        return [_rcl_value(item) for item in node.value]
    return rcl_scalar(node.value) if node.style is None else node.value


def load_ros_yaml(path: str | Path) -> Any:
    """Read a ROS parameter file's YAML with rcl's scalar types (:func:`rcl_scalar`).

    What a node is given from the file and what the offline commands read from it are then
    the same values: ``bulk_modulus: 1.2e9`` is a float for both, ``'1.2e9'`` a string.

    Raises:
        ParameterError: the file cannot be read or is not valid YAML (naming the file).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParameterError(f'{path}: cannot read the parameter file: '
                             f'{exc.strerror or exc}') from None
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        raise ParameterError(f'{path}: not valid YAML{where}: '
                             f'{exc.problem or exc.context}') from None
    except yaml.YAMLError as exc:
        raise ParameterError(f'{path}: not valid YAML: {exc}') from None
    return None if node is None else _rcl_value(node)


def node_sections(doc: Any, path: str | Path) -> dict[str, Mapping[str, Any]]:
    """Return the node sections of a parameter file: node name -> its ``ros__parameters``.

    A namespace may nest the node's key (``bench: plant_sim: ros__parameters:``): its name
    is then ``/bench/plant_sim``.

    Raises:
        ParameterError: the file is empty, not a mapping, or a section has no
            ``ros__parameters`` (naming the file).
    """
    if not isinstance(doc, Mapping) or not doc:
        raise ParameterError(f'{path}: not a ROS parameter file (empty or not a mapping; '
                             'expected "<node>: ros__parameters: ...")')
    sections: dict[str, Mapping[str, Any]] = {}

    def visit(mapping: Mapping[str, Any], prefix: str) -> None:
        for key, value in mapping.items():
            name = f'{prefix}/{str(key).strip("/")}' if prefix else str(key)
            if isinstance(value, Mapping) and 'ros__parameters' in value:
                params = value['ros__parameters']
                if params is not None and not isinstance(params, Mapping):
                    raise ParameterError(f'{path}: ros__parameters of {name!r} is not a '
                                         'mapping')
                sections[name] = params or {}
            elif isinstance(value, Mapping) and value:
                visit(value, name)
            else:
                raise ParameterError(f'{path}: not a ROS parameter file: {name!r} has no '
                                     'ros__parameters (expected "<node>: ros__parameters: '
                                     '...")')
    visit(doc, '')
    return sections


def section_matches(section: str, node_name: str, namespace: str = '/') -> bool:
    """Return True if a parameter file's section applies to node ``namespace/node_name``.

    rcl's rules: ``/**`` matches every node, ``*`` one name token, ``**`` any number of
    them; a section without a leading slash is absolute.
    """
    full = '/'.join(t for t in (namespace.strip('/'), node_name) if t)
    tokens = {'*': '[^/]+', '**': '.*'}
    pattern = '/'.join(tokens.get(t, re.escape(t)) for t in section.strip('/').split('/'))
    pattern = pattern.replace('/.*', '(/.*)?').replace('.*/', '(.*/)?')
    return re.fullmatch(pattern, full) is not None


def read_ros_params(path: str | Path, node_name: str) -> dict[str, Any]:
    """Read the ``ros__parameters`` of ``node_name`` from a ROS params file.

    The file is read as rcl reads it (:func:`load_ros_yaml`); every section that applies
    to the node (``/**``, its name, ``/<name>``, wildcards: :func:`section_matches`) is
    merged in file order.

    Returns:
        The nested mapping of parameters (empty if the node's sections are).

    Raises:
        ParameterError: if the file is not a ROS parameter file, has no section for the node
            or a parameter without a value.
    """
    sections = node_sections(load_ros_yaml(path), path)
    merged: dict[str, Any] = {}
    found = False
    for key, params in sections.items():
        if section_matches(key, node_name):
            found = True
            merged.update(flatten_mapping(params))
    if not found:
        raise ParameterError(f'{path}: no section for node {node_name!r} (sections: '
                             f'{", ".join(sections)})')
    empty = sorted(name for name, value in merged.items() if value is None)
    if empty:
        raise ParameterError(f'{path}: parameter(s) {", ".join(empty)} of {node_name!r} have '
                             "no value (write '' for an empty string)")
    return _unflatten(merged)


def load_params(cls: type[T], path: str | Path, node_name: str) -> T:
    """Load and validate dataclass ``cls`` from the ROS params file section ``node_name``."""
    data = read_ros_params(path, node_name)   # its errors name the file already
    try:
        return from_mapping(cls, data)
    except ParameterError as exc:
        raise ParameterError(f'{path}: {exc}') from None


def to_ros_yaml(obj: Any, node_name: str) -> str:
    """Write parameter dataclass ``obj`` as a ROS params file for ``node_name``."""
    return yaml.safe_dump({node_name: {'ros__parameters': _unflatten(flatten(obj))}},
                          sort_keys=False)


def split_mapping(data: Mapping[str, Any], *classes: type) -> list[dict[str, Any]]:
    """Split one node's parameters among several dataclasses by their top-level field names.

    A controller node's file holds node options (axis, timeouts) next to the law's gains in one
    flat namespace, so ``ros2 param set /linear_controller kp 2.0`` works.

    Raises:
        ParameterError: for a key that belongs to none of ``classes``.
    """
    parts: list[dict[str, Any]] = [{} for _ in classes]
    owners = {f.name: i for i, cls in enumerate(classes) for f in dataclasses.fields(cls)}
    for key, value in data.items():
        if key not in owners:
            raise ParameterError(f'unknown parameter {key}; known: {", ".join(sorted(owners))}')
        parts[owners[key]][key] = value
    return parts


def load_split(path: str | Path, node_name: str, *classes: type) -> list[Any]:
    """Load the section ``node_name`` of a ROS params file into several dataclasses."""
    data = read_ros_params(path, node_name)   # its errors name the file already
    try:
        return [from_mapping(cls, part) for cls, part in
                zip(classes, split_mapping(data, *classes))]
    except ParameterError as exc:
        raise ParameterError(f'{path}: {exc}') from None


def format_number(value: float) -> str:
    """YAML text of a float that PyYAML reads back as a float (1.0e+5, never 1e5)."""
    value = float(value)
    if value != 0.0 and (abs(value) >= 1e5 or abs(value) < 1e-3):
        mantissa, _, exp = f'{value:.12e}'.partition('e')
        mantissa = mantissa.rstrip('0')
    else:
        mantissa, _, exp = f'{value:.12g}'.partition('e')
    if mantissa.endswith('.'):
        mantissa += '0'
    if '.' not in mantissa and mantissa.lstrip('-').isdigit():
        mantissa += '.0'
    if not exp:
        return mantissa
    sign = '-' if exp.startswith('-') else '+'
    return f'{mantissa}e{sign}{exp.lstrip("+-").lstrip("0") or "0"}'


def to_commented_yaml(obj: Any, node_name: str, header: str = '') -> str:
    """ROS params file of dataclass ``obj`` with a comment per parameter (unit, range, source)."""
    lines = [f'# {line}'.rstrip() for line in header.splitlines()]
    lines += [f'{node_name}:', '  ros__parameters:']

    def emit(o: Any, indent: int) -> None:
        pad = ' ' * indent
        for f in dataclasses.fields(o):
            value = getattr(o, f.name)
            if dataclasses.is_dataclass(value):
                lines.append(f'{pad}{f.name}:')
                emit(value, indent + 2)
                continue
            spec: ParamSpec = f.metadata['spec']
            if isinstance(value, bool):
                text = 'true' if value else 'false'
            elif isinstance(value, float):
                text = format_number(value)
            elif isinstance(value, str):
                text = value
            else:
                text = str(value)
            for chunk in textwrap.wrap(f'{spec.description}; allowed {spec.range_text()}; '
                                       f'source: {spec.source}', 96 - indent):
                lines.append(f'{pad}# {chunk}')
            lines.append(f'{pad}{f.name}: {text}')

    emit(obj, 4)
    return '\n'.join(lines) + '\n'
