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
Injected message loss (a test and fault-injection option of the follower node, no rclpy).

``follower --ros-args -p drop_rate:=0.2 -p drop_seed:=7`` drops each received neighbour state and
leader reference with probability 0.2, independently, before anything looks at it: a dropped
message is as if it never arrived (not checked, not buffered, not "heard from"). Each link
(follower i hearing neighbour j, or the leader) has its own seeded stream, so a run's drop pattern
depends only on (drop_seed, i, sender, order of arrival) and a second run with the same seed drops
the same arrivals. For loss that reliable DDS can repair, drop packets instead
(multiagent_ptc/team/lossy_net.py).
"""

from __future__ import annotations

import math
import random

from .errors import ConfigError


def check_drop_parameters(rate, seed) -> None:
    """
    Check ``drop_rate`` (a probability in [0, 1)) and ``drop_seed`` (an integer >= 0).

    A one-line error otherwise.
    """
    if (
        isinstance(rate, bool)
        or not isinstance(rate, (int, float))
        or not math.isfinite(rate)
        or not 0 <= rate < 1
    ):
        raise ConfigError(
            'drop_rate',
            'must be a number in [0, 1) (the share of received messages to drop)',
            rate,
        )
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError('drop_seed', 'must be an integer >= 0', seed)


class Dropper:
    """
    A seeded Bernoulli process.

    :meth:`drop` is True with probability ``rate``, independently.
    """

    def __init__(self, rate: float, seed: int = 0, link: str = ''):
        check_drop_parameters(rate, seed)
        self.rate = float(rate)
        # a string seed is hashed with SHA-512 by random.seed: stable across runs and Python
        # versions
        self._random = random.Random(f'{seed}/{link}').random
        self.seen = 0
        self.dropped = 0

    def drop(self) -> bool:
        self.seen += 1
        if self.rate > 0.0 and self._random() < self.rate:
            self.dropped += 1
            return True
        return False
