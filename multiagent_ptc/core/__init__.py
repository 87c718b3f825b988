# Copyright 2026 The multiagent_ptc Authors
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

"""
The pure core: no rclpy import anywhere below this package.

Modules, one concept each: :mod:`.scenario` (load and validate a scenario file),
:mod:`.graph` (A, B, L, reachability, Lemma 1), :mod:`.arm` (Pinocchio plant),
:mod:`.predefined_time` (gamma, varpi, sig), :mod:`.rbf` (eq. 10), :mod:`.controller`
(eqs. 16, 27, 40, 46, 51), :mod:`.triggers` (eq. 40 and baselines), :mod:`.signals`
(leader reference, disturbance), :mod:`.agent` (one step of a batch of agents),
:mod:`.simulator` (the in-process team), :mod:`.metrics`, :mod:`.inputs` (the checks a
follower applies to every received message), :mod:`.outage` (communication outages: which link
is cut at which step, and the hold rule).
"""
