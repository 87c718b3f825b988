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

"""Errors the core raises: each carries a one-line message meant for the user."""

import reprlib

# the value as it may appear in a message: bounded however large or deep (YAML aliases of aliases
# can make a list of a billion entries from a few lines, or one that holds itself)
_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict, _REPR.maxset = 3, 8, 8, 4, 4
_REPR.maxstring, _REPR.maxlong, _REPR.maxother = 80, 40, 80

_LINE_BREAKS = {c: repr(c)[1:-1] for c in '\n\r\v\f\x1c\x1d\x1e\x85\u2028\u2029'}


def _one_line(text: str) -> str:
    """``text`` with every character that would break the line (str.splitlines) escaped."""
    return text.translate(str.maketrans(_LINE_BREAKS))


class ConfigError(ValueError):
    """
    A value the user gave breaks a rule.

    A scenario file's, a command-line flag's, a ROS parameter's, or a file the user points at.
    ``str()`` is one line: ``field: rule (got value)``; every entry point prints it and exits with
    code 2.
    """

    def __init__(self, field: str, rule: str, got=None, source: str | None = None):
        self.field = field
        self.rule = rule
        self.got = got
        self.source = source
        msg = f'{field}: {rule}'
        if got is not None:
            text = _REPR.repr(got)
            if len(text) > 80:
                text = text[:77] + '...'
            msg += f' (got {text})'
        if source:
            msg = f'{source}: {msg}'
        super().__init__(_one_line(msg))

    def with_source(self, source: str) -> 'ConfigError':
        return ConfigError(self.field, self.rule, self.got, source)


class SimulationDiverged(RuntimeError):
    """The closed loop left the finite/bounded region; the run stopped there."""

    def __init__(
        self,
        step: int,
        time: float,
        agent: int,
        what: str,
        hint: str = 'use a smaller simulation.dt or set simulation.torque_limit',
    ):
        self.step = step
        self.time = time
        self.agent = agent
        self.what = what
        self.hint = hint
        super().__init__(
            f'diverged at step {step} (t = {time:.4f} s), agent {agent + 1}: {what}; hint: {hint}'
        )
