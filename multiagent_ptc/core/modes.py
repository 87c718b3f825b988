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
The run modes: how a follower's time passes and which input it uses at step k.

``lockstep``: every node steps when its inputs of step k are there (a run equals the in-process
simulation); ``realtime``: every node steps on its own wall clock, with the newest inputs of step
<= k; ``bag``: a recorded run's inputs, read back (``multiagent-ptc rerun``).
"""

LOCKSTEP, REALTIME, BAG = 'lockstep', 'realtime', 'bag'
RUN_MODES = (LOCKSTEP, REALTIME)
"""The modes a team runs in (a node's ``mode`` parameter, the scenario tools' ``--mode``)."""
MODE_HELP = ' or '.join(RUN_MODES)
"""A ``mode`` parameter's description."""
MODE_RULE = 'must be ' + ' or '.join(repr(m) for m in RUN_MODES)
"""The rule of a node's ``mode`` parameter (one line naming it, exit code 2)."""
