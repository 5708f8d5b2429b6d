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

"""Optional numba compilation of the model and control kernels.

The kernels are scalar Python written so that numba can compile them (``cache=True``). Without
numba, or with ``HYDROSERVO_NO_NUMBA=1`` in the environment, the same functions run as plain
Python and give the same results, only slower.

numba's cache notices a change to a function's own file, not to the functions it calls from
other files (a control law changed under the compiled closed loop would be served stale). So
unless ``NUMBA_CACHE_DIR`` is set, compiled code is cached under
``~/.cache/hydroservo_ros/numba-<hash of the package sources>``: any edit starts a fresh cache.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any, Callable

try:
    if os.environ.get('HYDROSERVO_NO_NUMBA', '') not in ('', '0'):
        raise ImportError('disabled by HYDROSERVO_NO_NUMBA')
    import numba as _numba
except ImportError:  # pragma: no cover - depends on the environment
    _numba = None

#: True when kernels are compiled by numba.
COMPILED = _numba is not None


def _source_hash() -> str:
    package = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for path in sorted(package.rglob('*.py')):
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _set_cache_dir() -> None:
    if os.environ.get('NUMBA_CACHE_DIR'):
        return
    base = Path(os.environ.get('XDG_CACHE_HOME') or Path.home() / '.cache')
    cache = base / 'hydroservo_ros' / f'numba-{_numba.__version__}-{_source_hash()}'
    try:
        cache.mkdir(parents=True, exist_ok=True)
    except OSError:  # read-only home: numba falls back to __pycache__ next to the sources
        return
    _numba.config.CACHE_DIR = str(cache)


if _numba is not None:
    _set_cache_dir()


def njit(func: Callable[..., Any]) -> Callable[..., Any]:
    """Compile ``func`` with numba (nopython, cached) if available, else return it unchanged."""
    if _numba is None:
        return func
    return _numba.njit(cache=True, nogil=True)(func)


def is_cached(name: str) -> bool:
    """Return True when kernel ``name`` needs no compilation: no numba, or in numba's cache.

    Args:
        name: The kernel function's name (numba's index files are ``<module>.<name>-*.nbi``).
    """
    if _numba is None:
        return True
    root = Path(_numba.config.CACHE_DIR or Path(__file__).resolve().parents[1])
    return any(root.rglob(f'*.{name}-*.nbi'))


def backend() -> str:
    """Return the name of the kernel backend, for reports and benchmarks."""
    return f'numba {_numba.__version__}' if _numba is not None else 'python'
