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

"""One rule for the files a command writes, checked before the command does any work.

Every command that writes (experiment, report, compare, sweep, tune, tune-linear, identify)
names the files it owns in its output directory (names or glob patterns such as
``worst_*.yaml``). If any of them exists, the command refuses with exit code 2 and names
them; with ``--force`` it deletes exactly those (so no stale file of an earlier run is left
next to the new ones) and leaves everything else in the directory alone.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import shutil
from typing import Sequence


class OutputExistsError(Exception):
    """An output of the command exists and ``--force`` was not given."""


def add_force_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--force`` (replace the outputs of an earlier run) to a command's parser."""
    parser.add_argument('--force', action='store_true',
                        help='replace the outputs of an earlier run: delete the files this '
                             'command writes in the output directory, and only those '
                             '(default: refuse if any exists)')


def existing_outputs(directory: Path, owned: Sequence[str]) -> list[Path]:
    """Return the files and directories of ``owned`` (names or patterns) in ``directory``."""
    if not directory.is_dir():
        return []
    return sorted({path for pattern in owned for path in directory.glob(pattern)})


def claim(directory: str | Path, owned: Sequence[str], force: bool) -> Path:
    """Claim ``directory`` for a command that writes ``owned`` into it.

    Args:
        directory: The output directory (need not exist; it is not created here).
        owned: Names or glob patterns, relative to ``directory``, of what the command writes.
        force: Delete the existing ones instead of refusing.

    Returns:
        ``directory`` as a Path.

    Raises:
        OutputExistsError: some of ``owned`` exist and ``force`` is false, or ``directory``
            is a file.
    """
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise OutputExistsError(f'{directory} is a file, not an output directory')
    found = existing_outputs(directory, owned)
    if found and not force:
        names = ', '.join(p.name + ('/' if p.is_dir() else '') for p in found)
        raise OutputExistsError(f'{directory} holds the outputs of an earlier run ({names}); '
                                'pass --force to replace them, or choose another --out')
    for path in found:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
    return directory


def claim_file(path: str | Path, force: bool) -> Path:
    """Claim one output file (see :func:`claim`); a directory at ``path`` is refused."""
    path = Path(path)
    if path.is_dir():
        raise OutputExistsError(f'{path} is a directory; the output is a file')
    claim(path.parent, [path.name], force)
    return path


__all__ = ['add_force_argument', 'claim', 'claim_file', 'existing_outputs',
           'OutputExistsError']
