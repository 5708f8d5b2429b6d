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

"""Progress of the long commands on stderr: tqdm bars and one-line notes.

stdout keeps the results (tables, paths) so that it can be piped; everything about progress
goes to stderr. ``enabled=False`` (the commands' ``--no-progress``) silences both.
"""

from __future__ import annotations

import sys
from typing import Any

from tqdm import tqdm


class Progress:
    """A tqdm progress bar on stderr, updated with the count of items done so far.

    Args:
        total: Number of items expected. Where it is an upper bound (an optimizer that may
            stop early), :meth:`close` sets it to the count reached, so the bar never ends
            one short.
        desc: Label.
        enabled: False for no output at all.
        unit: What is counted.
    """

    def __init__(self, total: int, desc: str, enabled: bool = True, unit: str = 'run') -> None:
        self.total = int(total)
        self.done = 0
        self.enabled = enabled
        self._bar: Any = (tqdm(total=self.total, desc=desc, unit=unit, file=sys.stderr,
                               dynamic_ncols=True, leave=True) if enabled else None)

    def __call__(self, done: int) -> None:
        """Report that ``done`` items are finished."""
        if self._bar is not None and done > self.done:
            self._bar.update(done - self.done)
        self.done = max(self.done, done)

    def advance(self, count: int = 1) -> None:
        """Report ``count`` more items finished."""
        self(self.done + count)

    def close(self) -> None:
        """End the bar at the count reached."""
        if self._bar is None:
            return
        if self.done != self._bar.total:
            self._bar.total = self.done
            self._bar.refresh()
        self._bar.close()
        self._bar = None


def note(text: str, enabled: bool = True) -> None:
    """Print one progress note on stderr (e.g. what a silent phase is doing)."""
    if enabled:
        print(text, file=sys.stderr, flush=True)


def compile_note(kernel: str, enabled: bool = True) -> bool:
    """Say so on stderr when the compiled kernel ``kernel`` is not in numba's cache yet.

    Returns:
        True if the kernel will be compiled (15-60 s, once per installed version).
    """
    from hydroservo_ros.model._jit import is_cached
    cold = not is_cached(kernel)
    note('compiling kernels (first run only; cached for the next runs, 15-60 s)...',
         enabled and cold)
    return cold


__all__ = ['compile_note', 'note', 'Progress']
