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
The one way a kernel is compiled: ``numba.njit(cache=True)``, with numba imported on first call.

Importing numba costs about 0.5 s of CPU, and its first compilation (or cache load) about 0.25 s
more. The processes that read a scenario but never step an arm (the leader, the recorder, ``team``,
``validate``, ``analyze`` and the test workers' checks) never call a kernel, so they never pay it:
on two cores that is CPU the followers starting beside them get instead.

A kernel calls other kernels through its module's globals, which numba reads when it compiles. So
the first call binds every kernel defined so far at once: each becomes its numba dispatcher, and
every module of this package that holds a kernel by name gets the dispatcher in its place. A
kernel defined after that is compiled by numba directly; a caller outside the package that took a
kernel before the binding keeps a forwarder to the same dispatcher.
"""

from __future__ import annotations

import functools
import sys
import threading

_PACKAGE = __name__.split('.')[0]

_pending: list[Kernel] = []
_numba = None  # the numba module, once bound
_binding = threading.Lock()


class Kernel:
    """A function to compile with numba on first call (see the module's docstring)."""

    def __init__(self, func) -> None:
        functools.update_wrapper(self, func)  # __wrapped__: the Python function
        self.dispatcher = None

    def __call__(self, *args):
        if self.dispatcher is None:
            bind()
        return self.dispatcher(*args)


def kernel(func):
    """Decorate a kernel: ``numba.njit(cache=True)`` from its first call on."""
    if _numba is not None:
        return _numba.njit(cache=True)(func)
    pending = Kernel(func)
    _pending.append(pending)
    return pending


def bind() -> None:
    """Import numba; make every pending kernel its dispatcher, in every module of the package."""
    with _binding:
        if _numba is None:
            _bind()


def _bind() -> None:
    global _numba
    import numba

    for pending in _pending:
        pending.dispatcher = numba.njit(cache=True)(pending.__wrapped__)
    for name, module in list(sys.modules.items()):
        if module is None or not (name == _PACKAGE or name.startswith(_PACKAGE + '.')):
            continue
        names = vars(module)
        for key, value in list(names.items()):
            if type(value) is Kernel:
                names[key] = value.dispatcher
    _pending.clear()
    _numba = numba
