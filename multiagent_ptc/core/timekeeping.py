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
How a realtime follower kept its clock: the lateness of its steps and the age of its inputs.

Realtime step k is due at ``start + k dt`` (:func:`~.pacing.pace_realtime`). For each step the
follower computed, its **lateness** is how long after that time the step's state and τ went out, in
steps (0.3: a third of a period late); a step that went out more than one period late is an
**overrun**; a step whose whole period passed before it could start was **skipped** (the arm
coasted under the held τ). The **input age** of a computed step is how many steps old the oldest of
the neighbour and leader samples it used was (0: every one was step k's own).

A run **kept time** when the steps it missed (skipped or overran) are at most
:data:`MISSED_BOUND` of its steps. The bound is this project's choice (the paper runs one simulated
clock and has none): an operating system without realtime scheduling misses a step now and then
(start-up, a page fault, another process), which a controller tolerates; missing one step in
twenty is a run whose controller did not run at its rate, and its results are not the paper's
controller at that rate. The follower exits :data:`EXIT_LATE` after such a run.

Both distributions are histograms of fixed size (the memory stays the same however long the run):
lateness in :data:`LATENESS_BINS` bins per step up to :data:`LATENESS_RANGE` steps, ages in whole
steps up to :data:`AGE_RANGE`; anything beyond falls in the last bin (the maxima stay exact), and a
percentile there is given as the maximum (an upper bound).
"""

from __future__ import annotations

import numpy as np

MISSED_BOUND = 0.05  # share of a run's steps a realtime follower may miss and still keep time
EXIT_LATE = 4  # a realtime follower that ran to its end but did not keep time
LATENESS_BINS = 100  # histogram bins per step of lateness
LATENESS_RANGE = 16  # steps of lateness the histogram resolves; later ones share its last bin
AGE_RANGE = 4096  # steps of input age the histogram resolves


#: The keys of :meth:`Timekeeping.summary` with their types (a diagnostics value is a string).
SUMMARY_TYPES = {
    'lateness_p50': float,
    'lateness_p99': float,
    'lateness_max': float,
    'overruns': int,
    'skipped_steps': int,
    'missed_share': float,
    'input_age_p99': int,
    'input_age_max': int,
}


def _percentile(hist: np.ndarray, q: float) -> int:
    """Return the bin of the ``q``-th percentile (0..100) of a histogram (0 when it is empty)."""
    total = int(hist.sum())
    if total == 0:
        return 0
    rank = max(1, int(np.ceil(q / 100.0 * total)))
    return int(np.searchsorted(np.cumsum(hist), rank))


class Timekeeping:
    """One follower's lateness, overruns, skipped steps and input ages in a realtime run."""

    def __init__(self, bound: float = MISSED_BOUND):
        if not 0.0 <= bound <= 1.0:
            raise ValueError(f'bound must be a share in 0..1 (got {bound!r})')
        self.bound = bound
        self.lateness = np.zeros(LATENESS_RANGE * LATENESS_BINS + 1, dtype=np.int64)
        self.ages = np.zeros(AGE_RANGE + 1, dtype=np.int64)
        self.max_lateness = 0.0
        self.max_age = 0
        self.computed = 0
        self.overruns = 0  # computed steps that went out more than one period late
        self.skipped = 0  # steps whose period passed before they could start
        self.fell_behind = 0  # runs of skipped steps: the times the follower fell a period behind

    def step(self, lateness: float, age: int) -> None:
        """Count a computed step: ``lateness`` in steps after its time, ``age`` of its inputs."""
        lateness = max(0.0, float(lateness))
        self.computed += 1
        self.overruns += lateness > 1.0
        self.max_lateness = max(self.max_lateness, lateness)
        self.lateness[min(int(lateness * LATENESS_BINS), len(self.lateness) - 1)] += 1
        age = max(0, int(age))
        self.max_age = max(self.max_age, age)
        self.ages[min(age, AGE_RANGE)] += 1

    def skip(self, first: bool) -> None:
        """Count a skipped step (``first``: the first of a run of them)."""
        self.skipped += 1
        self.fell_behind += bool(first)

    @property
    def steps(self) -> int:
        return self.computed + self.skipped

    @property
    def missed(self) -> int:
        return self.skipped + self.overruns

    @property
    def missed_share(self) -> float:
        return self.missed / self.steps if self.steps else 0.0

    def lateness_at(self, q: float) -> float:
        """Return the ``q``-th percentile of the lateness, in steps (to 1/LATENESS_BINS)."""
        b = _percentile(self.lateness, q)
        if q >= 100 or b == len(self.lateness) - 1:  # past the range: the maximum bounds it
            return self.max_lateness
        return min(b / LATENESS_BINS, self.max_lateness)

    def age_at(self, q: float) -> int:
        """Return the ``q``-th percentile of the input age, in steps."""
        b = _percentile(self.ages, q)
        return self.max_age if q >= 100 or b == AGE_RANGE else min(b, self.max_age)

    def summary(self) -> dict:
        """Return what a follower's diagnostics and last line carry (:data:`SUMMARY_TYPES`)."""
        values = (
            self.lateness_at(50),
            self.lateness_at(99),
            self.max_lateness,
            self.overruns,
            self.skipped,
            self.missed_share,
            self.age_at(99),
            self.max_age,
        )
        return dict(zip(SUMMARY_TYPES, values))

    def line(self) -> str:
        """Return the summary in one phrase (a follower's last line, the team's report)."""
        s = self.summary()
        return (
            f'lateness p50 {s["lateness_p50"]:.2f} / p99 {s["lateness_p99"]:.2f} / max '
            f'{s["lateness_max"]:.2f} steps; {self.missed} of {self.steps} steps missed '
            f'({100 * s["missed_share"]:.1f} %: {self.skipped} skipped in {self.fell_behind} '
            f'runs, {self.overruns} overran); '
            f'input age p99 {s["input_age_p99"]} / max {s["input_age_max"]} steps'
        )

    def failure(self) -> str | None:
        """Say why the run did not keep time (over ``bound`` of its steps missed), else None."""
        if self.missed_share <= self.bound:
            return None
        return (
            f'did not keep time: {100 * self.missed_share:.1f} % of its steps missed (bound '
            f'{100 * self.bound:g} %, missed_steps_bound): {self.line()}'
        )


#: The timekeeping table of ``analyze`` for a realtime bag (metrics.format_table columns).
COLUMNS = [
    ('agent', 'agent', 'd'),
    ('late p50', 'lateness_p50', '.2f'),
    ('late p99', 'lateness_p99', '.2f'),
    ('late max', 'lateness_max', '.2f'),
    ('overran', 'overruns', 'd'),
    ('skipped', 'skipped_steps', 'd'),
    ('missed', 'missed_share', '%'),
    ('age p99', 'input_age_p99', 'd'),
    ('age max', 'input_age_max', 'd'),
]


def from_diagnostics(values: dict) -> dict | None:
    """Return a follower's timekeeping from its diagnostics' KeyValues (None: it has none)."""
    if not all(key in values for key in SUMMARY_TYPES):
        return None
    return {key: kind(values[key]) for key, kind in SUMMARY_TYPES.items()}
