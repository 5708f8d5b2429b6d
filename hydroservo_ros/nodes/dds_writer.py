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

"""The DDS writes of a composed process's 1 kHz topics, on a thread of their own.

In the composed graph the loop's messages reach its own nodes in-process
(:mod:`hydroservo_ros.nodes.intra_process`); DDS carries them only to other processes (the
recorder, ``ros2 topic echo``). A DDS write can block: while Fast DDS matches the endpoints
of a process that joins the graph (every ``ros2`` CLI call does), a write waited 6-10 ms
here, and the controllers' timing monitors tripped on the sample gap. So the loop's thread
queues the bytes and :class:`DdsWriter` writes them in order, on its own thread, through
rcl's ``rcl_publish_serialized_message`` called with the GIL released (``ctypes``; rclpy's
``publish`` holds the GIL while it writes, which would stall the loop all the same).

Where librcl cannot be loaded so, :func:`start` returns None and the publishers write
synchronously, as in a process of one node.
"""

from __future__ import annotations

from collections import deque
import ctypes
import threading
from typing import Any


class _Allocator(ctypes.Structure):
    """rcutils_allocator_t: not used by a publish; zeroed."""

    _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p),
                ('reallocate', ctypes.c_void_p), ('zero_allocate', ctypes.c_void_p),
                ('state', ctypes.c_void_p)]


class _SerializedMessage(ctypes.Structure):
    """rcl_serialized_message_t (rcutils_uint8_array_t)."""

    _fields_ = [('buffer', ctypes.c_void_p), ('buffer_length', ctypes.c_size_t),
                ('buffer_capacity', ctypes.c_size_t), ('allocator', _Allocator)]


#: Messages waiting at most; beyond it the oldest are dropped (counted): a writer stuck
#: for seconds must not grow the process without bound. 2 s of the composed graph's
#: 13 writes a sample at 1 kHz.
MAX_QUEUED = 26000


def _load_publish() -> Any:
    """Return rcl's ``rcl_publish_serialized_message`` (ctypes: the GIL released), or None."""
    try:
        lib = ctypes.CDLL('librcl.so')     # the library rclpy loaded (same soname)
        function = lib.rcl_publish_serialized_message
    except (OSError, AttributeError):
        return None
    function.argtypes = [ctypes.c_void_p, ctypes.POINTER(_SerializedMessage), ctypes.c_void_p]
    function.restype = ctypes.c_int
    return function


class DdsWriter:
    """Writes queued CDR bytes to their rclpy publishers, in order, on one thread.

    Args:
        publish: rcl's ``rcl_publish_serialized_message`` from :func:`_load_publish`.
    """

    def __init__(self, publish: Any) -> None:
        self._publish = publish
        self._queue: deque[tuple[Any, bytes]] = deque()
        self._ready = threading.Condition()
        self._stopping = False
        self.written = 0
        self.dropped = 0
        self.failed = 0
        self._thread = threading.Thread(target=self._run, name='dds writer', daemon=True)
        self._thread.start()

    def write(self, publisher: Any, data: bytes) -> None:
        """Queue ``data`` for ``publisher`` (an rclpy publisher); never blocks on DDS."""
        queue = self._queue
        queue.append((publisher, data))
        if len(queue) > MAX_QUEUED:
            queue.popleft()
            self.dropped += 1
        if len(queue) == 1:
            self.kick()

    def kick(self) -> None:
        """Wake the thread to write what waits."""
        if self._queue:
            with self._ready:
                self._ready.notify()

    def _run(self) -> None:
        queue = self._queue
        message = _SerializedMessage()
        while True:
            with self._ready:
                while not queue and not self._stopping:
                    self._ready.wait()
                if not queue and self._stopping:
                    return
            while queue:
                publisher, data = queue.popleft()
                self._write(publisher, data, message)

    def _write(self, publisher: Any, data: bytes, message: _SerializedMessage) -> None:
        try:
            with publisher.handle:     # the publisher is not destroyed while it writes
                pointer = publisher.handle.pointer
                buffer = ctypes.c_char_p(data)
                message.buffer = ctypes.cast(buffer, ctypes.c_void_p)
                message.buffer_length = message.buffer_capacity = len(data)
                ok = self._publish(pointer, ctypes.byref(message), None) == 0
        except Exception:  # noqa: BLE001 - a destroyed publisher: the message is lost
            ok = False
        if ok:
            self.written += 1
        else:
            self.failed += 1

    def flush_and_stop(self, timeout: float = 5.0) -> None:
        """Write what waits, then end the thread (before the publishers are destroyed)."""
        with self._ready:
            self._stopping = True
            self._ready.notify()
        self._thread.join(timeout)


def start() -> DdsWriter | None:
    """Start the writer thread; None where rcl's publish cannot be called without the GIL."""
    publish = _load_publish()
    return DdsWriter(publish) if publish is not None else None
