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
An exit deadline that needs no Python: ``_exit(code)`` from a POSIX timer's own thread.

A node's teardown was seen to hang inside ``Node.destroy_node`` with the interpreter lock held
(the C call does not release it, and the DDS clean-up it waits for never ends). Then no Python
thread runs again (a ``threading.Timer`` never fires), and only code outside the interpreter can
end the process. :class:`ExitTimer` asks the C library for a POSIX timer (``timer_create`` with
``SIGEV_THREAD``) whose expiry calls ``_exit`` itself in a thread of the C library, with the
timer's value as its argument: the exit code the process would have had. Linux with glibc
(``timer_create`` in libc or librt); elsewhere :meth:`ExitTimer.arm` returns False and the caller
keeps only its Python deadline.
"""

from __future__ import annotations

import ctypes
import ctypes.util

from ..core.stamps import NS_PER_S

CLOCK_MONOTONIC = 1
SIGEV_THREAD = 2


class _Sigevent(ctypes.Structure):
    """glibc's ``struct sigevent`` (64 bytes) in its ``SIGEV_THREAD`` form."""

    _fields_ = [
        ('value', ctypes.c_void_p),  # union sigval: the int argument of the function, widened
        ('signo', ctypes.c_int),
        ('notify', ctypes.c_int),
        ('function', ctypes.c_void_p),  # void (*)(union sigval)
        ('attribute', ctypes.c_void_p),  # pthread_attr_t *
        ('_pad', ctypes.c_int * 8),
    ]


class _Timespec(ctypes.Structure):
    _fields_ = [('sec', ctypes.c_long), ('nsec', ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [('interval', _Timespec), ('value', _Timespec)]


def _libc():
    """Return (libc, the library holding timer_create), or None where there is none."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if hasattr(libc, 'timer_create'):  # glibc >= 2.34
            return libc, libc
        rt = ctypes.util.find_library('rt')
        return (libc, ctypes.CDLL(rt, use_errno=True)) if rt else None
    except (OSError, AttributeError):
        return None


class ExitTimer:
    """One pending ``_exit(code)`` at a monotonic deadline: re-armed with a new code, cancelled."""

    def __init__(self):
        self._timer = None
        self._libs = None

    def arm(self, seconds: float, code: int) -> bool:
        """
        End the process with ``code`` in ``seconds`` (replacing a pending exit); True if armed.

        False where the C library has no such timer.
        """
        self.cancel()
        if self._libs is None:
            self._libs = _libc() or ()
        if not self._libs:
            return False
        libc, rt = self._libs
        event = _Sigevent()
        event.value = int(code) & 0xFF
        event.notify = SIGEV_THREAD
        event.function = ctypes.cast(libc._exit, ctypes.c_void_p).value
        timer = ctypes.c_void_p()
        if rt.timer_create(CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(timer)) != 0:
            return False
        whole = int(seconds)
        when = _Itimerspec(_Timespec(0, 0), _Timespec(whole, int((seconds - whole) * NS_PER_S)))
        if rt.timer_settime(timer, 0, ctypes.byref(when), None) != 0:
            rt.timer_delete(timer)
            return False
        self._timer = timer
        return True

    def cancel(self) -> None:
        if self._timer is not None and self._libs:
            self._libs[1].timer_delete(self._timer)
        self._timer = None
