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

"""The receive socket under a python-can bus: its kernel buffer and its drop counter.

python-can 4.6 sets no receive buffer size on its sockets (``udp_multicast``, ``socketcan``):
they get the kernel's default (``net.core.rmem_default``, 208 KiB here), about 200 frames of
either kind, so a burst of frames faster than the receive thread overflows it and the kernel
drops the rest, unseen by any counter of python-can. :func:`set_receive_buffer` sets
``SO_RCVBUF`` on the bus's socket (through ``bus.fileno()``, on a duplicate of the
descriptor: the option belongs to the socket), with ``SO_RCVBUFFORCE`` first, which goes past
``net.core.rmem_max`` where the process may (CAP_NET_ADMIN); without it the size is capped at
``rmem_max`` (raise it with ``sysctl net.core.rmem_max=...`` on the rig PC).
:func:`socket_drops` reads the kernel's drop counter of a UDP socket (Linux
``/proc/self/net/udp``), which tells a drop in the kernel from one in the bridge.

Sizes are in bytes; the kernel doubles the requested ``SO_RCVBUF`` for its bookkeeping and
reports the doubled value, which is what is returned.
"""

from __future__ import annotations

import os
from pathlib import Path
import socket
import stat
from typing import Any

#: linux/asm-generic/socket.h: SO_RCVBUFFORCE (Python's socket module does not name it).
SO_RCVBUFFORCE = 33


def bus_socket_fd(bus: Any) -> int | None:
    """Return the descriptor of ``bus``'s socket, None where the bus has none (virtual)."""
    try:
        fd = int(bus.fileno())
    except (NotImplementedError, AttributeError, OSError, ValueError, TypeError):
        return None
    try:
        return fd if fd >= 0 and stat.S_ISSOCK(os.fstat(fd).st_mode) else None
    except OSError:
        return None


def set_receive_buffer(bus: Any, size: int) -> int | None:
    """Ask for a ``size`` byte kernel receive buffer on ``bus``'s socket.

    Args:
        bus: An open python-can bus.
        size: Requested size [bytes]; 0 leaves the kernel's default.

    Returns:
        The buffer size the kernel reports afterwards [bytes] (doubled, see the module
        docstring), None where the bus has no socket or the option cannot be read.
    """
    fd = bus_socket_fd(bus)
    if fd is None:
        return None
    sock = socket.socket(fileno=os.dup(fd))
    try:
        if size > 0:
            try:
                sock.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, size)
            except OSError:                      # no CAP_NET_ADMIN: capped at rmem_max
                try:
                    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, size)
                except OSError:
                    pass
        return int(sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF))
    except OSError:
        return None
    finally:
        sock.close()


def socket_drops(bus: Any) -> int | None:
    """Return the kernel's drop counter of ``bus``'s UDP socket (None if not a UDP socket).

    The ``drops`` column of ``/proc/self/net/udp`` and ``udp6`` for the socket's inode:
    datagrams that arrived while its receive buffer was full (Linux only).
    """
    fd = bus_socket_fd(bus)
    if fd is None:
        return None
    try:
        inode = str(os.fstat(fd).st_ino)
    except OSError:
        return None
    for name in ('udp', 'udp6'):
        try:
            lines = Path('/proc/self/net', name).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) > 12 and fields[9] == inode:
                return int(fields[12])
    return None
