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

"""Helpers of the in-process CAN tests: python-can's ``virtual`` bus, fresh channels, codecs."""

from __future__ import annotations

import dataclasses
from typing import Any
import uuid

import can
from hydroservo_ros.can.bridge import BridgeParams, load_bridge_params, resolve_config_file
from hydroservo_ros.can.codec import E2EParams, FrameCodec, load_database

#: Per axis: the valve command message of the DBC and its PWM signal.
CMD = {'compression': ('ValveCmdCompression', 'ValvePwmCompression'),
       'traction': ('ValveCmdTraction', 'ValvePwmTraction')}


def channel(tag: str) -> str:
    """Return a virtual-bus channel name of its own (no other test shares it)."""
    return f'test-{tag}-{uuid.uuid4().hex[:8]}'


def bridge_params(ch: str, **changes: Any) -> BridgeParams:
    """Return the shipped bridge parameters on the virtual bus ``ch``, with ``changes``."""
    return dataclasses.replace(load_bridge_params(), interface='virtual', channel=ch, **changes)


def peer(ch: str, **kwargs: Any) -> can.BusABC:
    """Return another node on the virtual bus ``ch`` (it does not hear its own frames)."""
    return can.Bus(interface='virtual', channel=ch, receive_own_messages=False,
                   ignore_config=True, **kwargs)


def new_codec(e2e: E2EParams | None = None) -> FrameCodec:
    """Return a codec of its own (own counters), as the other node on the bus has."""
    params = BridgeParams()
    return FrameCodec(load_database(resolve_config_file(params.dbc_file)), e2e or params.e2e)


def drain(bus: can.BusABC, timeout: float = 0.0) -> list[can.Message]:
    """Return every frame waiting on ``bus`` (the first one waited for up to ``timeout`` s)."""
    out = []
    while (msg := bus.recv(timeout=timeout)) is not None:
        out.append(msg)
        timeout = 0.0
    return out
