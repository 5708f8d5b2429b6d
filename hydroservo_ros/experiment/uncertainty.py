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

"""Parametric uncertainty of the bench: the ``--vary`` grammar and seeded variant generation.

A specification ``NAME=AMOUNT[:DISTRIBUTION]`` multiplies one or several fields of
:class:`~hydroservo_ros.model.parameters.BenchParams` by a random factor f, one draw per
variant:

* ``NAME=P%``: f = 1 + P/100 * w, w in [-1, 1];

  - ``uniform`` (the default): w uniform on [-1, 1], so the field is uniform within +-P %;
  - ``normal``: w = z / 2 with z standard normal truncated to [-2, 2], i.e. a normal of
    sigma = P/2 % cut at +-2 sigma = +-P % (the same support as ``uniform``, about 95 % of
    an untruncated normal's mass).

  P must lie in [0, 100): a factor must stay positive.
* ``NAME=xK`` (K >= 1): f = K ** w, a log-uniform factor in [1/K, K] (``uniform``), or
  log-normal with sigma = ln(K)/2 truncated at +-2 sigma (``normal``): one decade for
  ``leakage=x10``.

The distribution is ``uniform`` unless the specification ends in ``:normal`` or the
``distribution`` argument of :func:`parse_specs` (the ``--distribution`` option) says
``normal``; a suffix ``:uniform`` overrides that.

``NAME`` is a group of :data:`GROUPS` or the dotted name of one float field: axis fields
relative to the swept axis (``valve.k1_pos``), or absolute (``compression.valve.k1_pos``,
``fluid.density``). All fields of a group share one factor (fully correlated: ``deadzone``
widens or narrows both edges together; write ``valve.deadzone_pos=20%
valve.deadzone_neg=20%`` for independent edges).

Draws: the factors of a specification come from ``numpy.random.default_rng([seed,
crc32(NAME)])``, one uniform number per variant in variant order, so a seeded run is
reproducible, a specification's draws do not depend on which other specifications are given,
and the first n variants of a larger sweep are the n variants of a smaller one.

Validation: a value outside its field's allowed range (the ``low``/``high`` of its
:class:`~hydroservo_ros.params.ParamSpec`) is **clipped** to that range and counted in
:attr:`VariantSet.clipped`. A variant that then breaks a cross-field constraint of the bench
(relief pressure above supply pressure, dead zone inside +-xv_max, rod smaller than bore) is
**rejected**: :func:`generate` raises :class:`~hydroservo_ros.params.ParameterError` naming
the variant and the constraint, and the sweep does not run (silently dropping variants would
bias the distribution). Every varied value is rounded to the 12-13 significant digits that
:func:`~hydroservo_ros.params.format_number` writes, so a variant written as a bench YAML
replays bit-identically.
"""

from __future__ import annotations

from collections import abc
import dataclasses
from dataclasses import dataclass
import math
import re
from typing import Any, Sequence
import zlib

from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.params import flatten, format_number, iter_specs, ParameterError, ParamSpec
import numpy as np

DISTRIBUTIONS = ('uniform', 'normal')

#: The default uncertainty set (the issue's and docs/robustness.md's).
DEFAULT_UNCERTAINTY: tuple[str, ...] = ('mass=20%', 'beta=30%', 'deadzone=20%', 'supply=10%',
                                        'leakage=x10', 'friction=50%')

#: Named groups: fields multiplied by one shared factor. ``{axis}.`` is the swept axis.
GROUPS: dict[str, tuple[str, ...]] = {
    'mass': ('{axis}.load.mass',),
    'beta': ('fluid.bulk_modulus',),
    'deadzone': ('{axis}.valve.deadzone_pos', '{axis}.valve.deadzone_neg'),
    'supply': ('supply.supply_pressure',),
    'leakage': tuple(f'{{axis}}.valve.c{i}' for i in range(1, 5)),
    'friction': ('{axis}.friction.coulomb', '{axis}.friction.viscous',
                 '{axis}.friction.zeta'),
    'flow': ('{axis}.valve.k1_pos', '{axis}.valve.k1_neg', '{axis}.valve.k2_pos',
             '{axis}.valve.k2_neg'),
    'orifice': ('{axis}.valve.orifice_diameter',),
    'density': ('fluid.density',),
    'dead_volume': ('{axis}.cylinder.dead_volume_bottom', '{axis}.cylinder.dead_volume_rod'),
    'relief': ('{axis}.valve.relief_pressure',),
}

#: What each group means, for --help and the docs.
GROUP_HELP: dict[str, str] = {
    'mass': 'moving mass M',
    'beta': 'bulk modulus beta',
    'deadzone': 'both dead-zone edges d_z+, d_z- of the valve',
    'supply': 'supply pressure P_p',
    'leakage': 'dead-zone leakages c1..c4',
    'friction': 'Coulomb, viscous and dynamic-loss friction',
    'flow': 'valve opening coefficients k1+-, k2+-',
    'orifice': 'orifice diameter d',
    'density': 'oil density rho',
    'dead_volume': 'chamber dead volumes V1_0, V2_0',
    'relief': 'relief-valve cracking pressure',
}

_BENCH_GROUPS = ('fluid.', 'supply.', 'simulation.', 'pump_sensor.')
_AXES = ('compression', 'traction')
_SPEC = re.compile(r'^(?P<name>[A-Za-z_][\w.]*)=(?:(?P<pct>[0-9.]+(?:[eE][-+]?\d+)?)%|'
                   r'[xX](?P<fac>[0-9.]+(?:[eE][-+]?\d+)?))(?::(?P<dist>\w+))?$')
#: Truncation of the normal draws [standard deviations].
NORMAL_CUT = 2.0


@dataclass(frozen=True)
class UncertainSpec:
    """One parsed ``--vary`` specification.

    Attributes:
        name: The name as written (group or dotted field).
        mode: 'percent' (factor 1 + P w) or 'factor' (factor K ** w).
        amount: P as a fraction (0.2 for 20 %) or K.
        distribution: 'uniform' or 'normal'.
        fields: Absolute dotted BenchParams field names multiplied by the factor.
    """

    name: str
    mode: str
    amount: float
    distribution: str
    fields: tuple[str, ...]

    @property
    def text(self) -> str:
        """Return the specification in ``--vary`` syntax (normalized)."""
        amount = (f'{self.amount * 100:g}%' if self.mode == 'percent'
                  else f'x{self.amount:g}')
        return f'{self.name}={amount}:{self.distribution}'

    def factor_range(self) -> tuple[float, float]:
        """Smallest and largest factor this specification can draw."""
        if self.mode == 'percent':
            return 1.0 - self.amount, 1.0 + self.amount
        return 1.0 / self.amount, self.amount

    def factors(self, unit: np.ndarray) -> np.ndarray:
        """Return the factors of uniform draws ``unit`` in [0, 1) (see the module docstring)."""
        from scipy.special import ndtr, ndtri

        unit = np.asarray(unit, dtype=float)
        if self.distribution == 'uniform':
            w = 2.0 * unit - 1.0
        else:
            lo = ndtr(-NORMAL_CUT)
            w = ndtri(lo + unit * (1.0 - 2.0 * lo)) / NORMAL_CUT
        if self.mode == 'percent':
            return 1.0 + self.amount * w
        return self.amount ** w


def _float_fields() -> dict[str, ParamSpec]:
    return {name: spec for name, kind, spec, _ in iter_specs(BenchParams) if kind is float}


def resolve_fields(name: str, axis: str) -> tuple[str, ...]:
    """Absolute dotted field names of a group or field ``name`` for the swept ``axis``.

    Raises:
        ParameterError: for an unknown group or field, or a field that is not a float.
    """
    if axis not in _AXES:
        raise ParameterError(f'unknown axis {axis!r}; allowed: {", ".join(_AXES)}')
    if name in GROUPS:
        return tuple(f.format(axis=axis) for f in GROUPS[name])
    if '.' not in name:
        raise ParameterError(f'unknown uncertainty {name!r}; groups: {", ".join(GROUPS)}, or '
                             'a dotted bench field such as valve.k1_pos')
    full = name if name.startswith(_BENCH_GROUPS) or name.split('.')[0] in _AXES \
        else f'{axis}.{name}'
    if full not in _float_fields():
        raise ParameterError(f'uncertainty {name!r}: {full} is not a numeric bench parameter')
    return (full,)


def parse_spec(text: str, axis: str = 'compression',
               distribution: str = 'uniform') -> UncertainSpec:
    """Parse one ``NAME=P%[:dist]`` or ``NAME=xK[:dist]`` specification.

    Args:
        text: The specification.
        axis: Swept axis (axis fields of groups and relative names refer to it).
        distribution: Default distribution, 'uniform' or 'normal'.

    Raises:
        ParameterError: for bad syntax, an unknown name or an amount out of range.
    """
    m = _SPEC.match(text.strip())
    if m is None:
        raise ParameterError(f'bad uncertainty {text!r}: expected NAME=P% (uniform +-P %) or '
                             'NAME=xK (log-uniform factor in [1/K, K]), optionally '
                             'followed by :uniform or :normal')
    dist = m.group('dist') or distribution
    if dist not in DISTRIBUTIONS:
        raise ParameterError(f'uncertainty {text!r}: unknown distribution {dist!r}; allowed: '
                             f'{", ".join(DISTRIBUTIONS)}')
    try:
        if m.group('pct') is not None:
            mode, amount = 'percent', float(m.group('pct')) / 100.0
            ok = 0.0 <= amount < 1.0
        else:
            mode, amount = 'factor', float(m.group('fac'))
            ok = math.isfinite(amount) and amount >= 1.0
    except ValueError:
        ok = False
    if not ok:
        raise ParameterError(f'uncertainty {text!r}: P must lie in [0, 100) % and K >= 1')
    name = m.group('name')
    return UncertainSpec(name, mode, amount, dist, resolve_fields(name, axis))


def parse_specs(texts: Sequence[str], axis: str = 'compression',
                distribution: str = 'uniform') -> list[UncertainSpec]:
    """Parse several specifications; a field may be varied by one specification only.

    Raises:
        ParameterError: as :func:`parse_spec`, or for a field named twice.
    """
    specs = [parse_spec(t, axis, distribution) for t in texts]
    seen: dict[str, str] = {}
    for s in specs:
        for f in s.fields:
            if f in seen:
                raise ParameterError(f'{f} is varied by both {seen[f]!r} and {s.name!r}')
            seen[f] = s.name
    return specs


def round_yaml(value: float) -> float:
    """Return ``value`` rounded as :func:`~hydroservo_ros.params.format_number` writes it."""
    return float(format_number(value))


@dataclass
class VariantSet:
    """Bench variants drawn from uncertainty specifications.

    Attributes:
        base: The nominal bench.
        axis: Swept axis.
        specs: The specifications.
        seed: Seed of the draws.
        factors: (n, len(specs)) factor of every specification for every variant.
        benches: The n variant benches.
        values: Varied field -> (n,) values after rounding and clipping.
        clipped: Varied field -> number of variants whose value was clipped to its range.
    """

    base: BenchParams
    axis: str
    specs: list[UncertainSpec]
    seed: int
    factors: np.ndarray
    benches: list[BenchParams]
    values: dict[str, np.ndarray]
    clipped: dict[str, int]

    def __len__(self) -> int:
        """Return the number of variants."""
        return len(self.benches)

    def describe(self, i: int) -> dict[str, Any]:
        """Varied values of variant ``i``, with the factor of each specification."""
        return {
            'variant': i,
            'factors': {s.name: float(self.factors[i, j]) for j, s in enumerate(self.specs)},
            'values': {f: float(v[i]) for f, v in self.values.items()},
        }


def draw_units(spec_name: str, seed: int, n: int, start: int = 0) -> np.ndarray:
    """Uniform draws in [0, 1) of one specification (see the module docstring).

    Returns the draws of variants ``start`` to ``start + n - 1``: the generator is advanced
    past the first ``start`` draws (one 64-bit output per draw), so a variant's draw depends
    on its index only, whichever range it is drawn in.
    """
    rng = np.random.default_rng([int(seed), zlib.crc32(spec_name.encode())])
    if start:
        rng.bit_generator.advance(int(start))
    return rng.random(n)


class LazyBenches(abc.Sequence):
    """The benches of drawn values, each built (and validated) when first read.

    For a distributed sweep, whose workers build their own variants: the client reads only
    the few it writes out (the worst ones), not all n.
    """

    def __init__(self, base: BenchParams, values: dict[str, np.ndarray], n: int) -> None:
        self._base, self._values, self._n = base, values, n
        self._built: dict[int, BenchParams] = {}

    def __len__(self) -> int:
        """Return the number of variants."""
        return self._n

    def __getitem__(self, i):
        """Return variant ``i`` (a list for a slice)."""
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(self._n))]
        k = range(self._n)[i]
        if k not in self._built:
            self._built[k] = _build(self._base, {f: v[k:k + 1] for f, v in
                                                 self._values.items()}, k, 1)[0]
        return self._built[k]


def generate(base: BenchParams, specs: Sequence[UncertainSpec], n: int, seed: int = 0,
             axis: str = 'compression', build: bool = True) -> VariantSet:
    """Draw ``n`` bench variants of ``base``.

    Args:
        base: Nominal bench.
        specs: Parsed specifications (:func:`parse_specs`).
        n: Number of variants (>= 1).
        seed: Seed of the draws (>= 0).
        axis: Swept axis (recorded; the specifications already name absolute fields).
        build: False: draw the values only; the benches are a :class:`LazyBenches`, each
            built and checked when read (a distributed sweep's workers check theirs).

    Raises:
        ParameterError: a variant breaks a cross-field constraint (it is rejected), or bad n.
    """
    if n < 1:
        raise ParameterError(f'number of variants n = {n!r} must be at least 1')
    factors, values, clipped = _draw(base, specs, seed, 0, n)
    benches = _build(base, values, 0, n) if build else LazyBenches(base, values, n)
    return VariantSet(base, axis, list(specs), int(seed), factors, benches, values, clipped)


def generate_range(base: BenchParams, specs: Sequence[UncertainSpec], seed: int, start: int,
                   stop: int) -> list[BenchParams]:
    """Return variants ``start`` to ``stop - 1`` of :func:`generate`, without the others.

    Each variant is drawn from its index (:func:`draw_units`), so these benches equal
    ``generate(base, specs, n, seed).benches[start:stop]`` for any n >= stop: a worker of a
    distributed sweep draws its own chunk of variants.

    Raises:
        ParameterError: a variant breaks a cross-field constraint, or a bad range.
    """
    if not 0 <= start <= stop:
        raise ParameterError(f'bad variant range {start}..{stop}')
    if start == stop:
        return []
    _, values, _ = _draw(base, specs, seed, start, stop - start)
    return _build(base, values, start, stop - start)


def _draw(base: BenchParams, specs: Sequence[UncertainSpec], seed: int, start: int,
          n: int) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, int]]:
    """Return the factors, values and clip counts of variants ``start`` .. ``start + n - 1``."""
    if seed < 0:
        raise ParameterError(f'seed = {seed!r} must be non-negative')
    ranges = _float_fields()
    flat = flatten(base)
    factors = np.empty((n, len(specs)))
    values: dict[str, np.ndarray] = {}
    clipped: dict[str, int] = {}
    for j, s in enumerate(specs):
        factors[:, j] = s.factors(draw_units(s.name, seed, n, start))
        for f in s.fields:
            raw = np.array([round_yaml(v) for v in float(flat[f]) * factors[:, j]])
            spec = ranges[f]
            lo = -math.inf if spec.low is None else spec.low
            hi = math.inf if spec.high is None else spec.high
            vals = np.clip(raw, lo, hi)
            clipped[f] = int(np.count_nonzero(vals != raw))
            values[f] = vals
    return factors, values, clipped


def _build(base: BenchParams, values: dict[str, np.ndarray], start: int,
           n: int) -> list[BenchParams]:
    """Return the ``n`` benches of drawn values (numbered from ``start`` in errors)."""
    benches = []
    for i in range(n):
        try:
            benches.append(replace_fields(base, {f: float(v[i]) for f, v in values.items()}))
        except ParameterError as exc:
            varied = ', '.join(f'{f} = {float(v[i]):g}' for f, v in values.items())
            raise ParameterError(f'variant {start + i} ({varied}) rejected: {exc}') from None
    return benches


def replace_fields(obj: Any, changes: dict[str, float], prefix: str = '') -> Any:
    """Return ``obj`` with dotted fields replaced, re-running its groups' ``validate`` checks.

    The values must already lie in their fields' ranges (:func:`generate` clips them); the
    cross-field checks (``validate`` of every group on a changed path) are run here.

    Raises:
        ParameterError: a cross-field constraint is broken.
    """
    if not changes:
        return obj
    heads: dict[str, dict[str, float]] = {}
    direct: dict[str, float] = {}
    for name, value in changes.items():
        head, _, rest = name.partition('.')
        if rest:
            heads.setdefault(head, {})[rest] = value
        else:
            direct[head] = value
    direct.update({h: replace_fields(getattr(obj, h), sub, f'{prefix}{h}.')
                   for h, sub in heads.items()})
    new = dataclasses.replace(obj, **direct)
    validate = getattr(new, 'validate', None)
    if validate is not None:
        validate(prefix)
    return new


def nominal_variants(base: BenchParams, n: int, axis: str = 'compression') -> VariantSet:
    """Return a :class:`VariantSet` of ``n`` copies of the nominal bench (zero variation)."""
    return generate(base, [], n, 0, axis)
