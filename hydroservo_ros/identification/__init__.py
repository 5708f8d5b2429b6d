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

"""Identification of the bench parameters from recorded bags (docs/identification.md).

:mod:`.fit` holds the method (segment-wise output error, scipy least squares, confidence
intervals and identifiability), :mod:`.kernel` the compiled replay, :mod:`.cli` the
``python -m hydroservo_ros identify`` command.
"""
