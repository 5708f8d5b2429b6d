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

"""Command-line options of the reference profile, shared by ``experiment``, ``sweep`` and ``tune``.

Times in s; the profile parameters carry the units of
:class:`~hydroservo_ros.experiment.profiles.ProfileParams`.
"""

from __future__ import annotations

import argparse
from typing import Any

from hydroservo_ros.experiment.profiles import PROFILE_KINDS, ProfileParams
from hydroservo_ros.params import check_value, spec_of

#: The numeric profile parameters, each an option ``--<name-with-dashes>``.
PROFILE_FIELDS = ('amplitude', 'offset', 'frequency', 'ramp_time', 'hold_time', 'start_delay',
                  'excite_duration', 'excite_bandwidth', 'excite_step', 'position_min',
                  'position_max', 'guard_margin')


def positive_seconds(text: str) -> float:
    """Argparse type of ``--duration`` and ``--period``: a finite time above 0 s."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number of seconds') from None
    if not 0.0 < value < float('inf'):
        raise argparse.ArgumentTypeError(f'{text} s: must be a time above 0 s')
    return value


def add_profile_arguments(parser: argparse.ArgumentParser,
                          duration_help: str = 'simulated time [s]') -> None:
    """Add --profile, the profile parameters, --duration, --period and --t-start."""
    parser.add_argument('--profile', choices=PROFILE_KINDS, default='sine',
                        help='reference profile (default: %(default)s)')
    defaults = ProfileParams()
    for name in PROFILE_FIELDS:
        spec = spec_of(ProfileParams, name)
        parser.add_argument('--' + name.replace('_', '-'), type=float,
                            default=getattr(defaults, name),
                            help=f'{spec.description} [{spec.unit}] (default: %(default)s)')
    parser.add_argument('--duration', type=positive_seconds, default=20.0,
                        help=f'{duration_help} (default: %(default)s)')
    parser.add_argument('--period', type=positive_seconds, default=1e-3,
                        help='control period [s] (default: %(default)s)')
    parser.add_argument('--t-start', type=float, default=None,
                        help='start of the metrics window [s] (default: after the first '
                             'sine period, else 0)')


def profile_from_args(args: argparse.Namespace) -> ProfileParams:
    """Return the validated reference profile of the options.

    Raises:
        ParameterError: a profile parameter is out of range (named as its option).
    """
    values: dict[str, Any] = {'kind': args.profile}
    for name in PROFILE_FIELDS:
        values[name] = check_value('--' + name.replace('_', '-'), getattr(args, name), float,
                                   spec_of(ProfileParams, name))
    return ProfileParams(**values)


def default_t_start(profile: ProfileParams, duration: float) -> float:
    """Return the metrics window start: after the first sine period (as the paper reports).

    0 for other profiles, and for runs too short to hold more than one sine period.
    """
    if profile.kind == 'sine' and profile.frequency > 0.0:
        start = profile.start_delay + 1.0 / profile.frequency
        return start if start < duration else 0.0
    return 0.0


def window_start(args: argparse.Namespace, profile: ProfileParams) -> float:
    """Return the metrics window start [s] of the options: --t-start, else the default."""
    return default_t_start(profile, args.duration) if args.t_start is None else args.t_start


def profile_options(profile: ProfileParams, duration: float, period: float) -> str:
    """Return the ``experiment`` options that reproduce a profile, duration and period."""
    parts = [f'--profile {profile.kind}']
    parts += [f'--{n.replace("_", "-")} {getattr(profile, n):g}' for n in PROFILE_FIELDS]
    parts += [f'--duration {duration:g}', f'--period {period:g}']
    return ' '.join(parts)


__all__ = ['PROFILE_FIELDS', 'add_profile_arguments', 'default_t_start', 'profile_from_args',
           'profile_options', 'window_start']
