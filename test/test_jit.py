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
The kernels' compilation on first call (core/jit.py), each in a fresh interpreter.

A process that only reads a scenario never imports numba; the first kernel call binds every
kernel in every module of the package, so the kernels call one another compiled.
"""

import subprocess
import sys

from conftest import child_env, PAPER, REPO

READ_ONLY = f"""
import sys
from multiagent_ptc.core import scenario
sc = scenario.load({str(PAPER)!r})
sc.controller.gamma
print('numba' in sys.modules)
"""

BOUND = f"""
import sys
from multiagent_ptc.core import agent, arm, controller, jit, predefined_time, rbf
from multiagent_ptc.core.predefined_time import sig as taken_before
from multiagent_ptc.core.scenario import load
print('numba' in sys.modules)
batch = agent.AgentBatch(load({str(PAPER)!r}), [0])
batch.warm_up()
left = [
    (m.__name__, k) for m in (agent, arm, controller, predefined_time, rbf)
    for k, v in vars(m).items() if type(v) is jit.Kernel
]
print(left)
print(type(controller.sig).__name__, controller.sig is predefined_time.sig)
print(taken_before(-4.0, 0.5), predefined_time.sig(-4.0, 0.5))


@jit.kernel
def late(x):
    return 2.0 * x


print(type(late).__name__, late(1.5))
"""


def run(code: str, tmp_path) -> list[str]:
    script = tmp_path / 'script.py'  # a file: numba caches a kernel by its source file
    script.write_text(code)
    out = subprocess.run(
        [sys.executable, str(script)],
        cwd=REPO,
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    return out.stdout.splitlines()


def test_reading_a_scenario_imports_no_numba(tmp_path):
    assert run(READ_ONLY, tmp_path) == ['False']


def test_the_first_call_binds_every_kernel_in_every_module(tmp_path):
    before, left, kinds, values, late = run(BOUND, tmp_path)
    assert before == 'False'
    assert left == '[]'  # no module still holds a forwarder
    assert kinds == 'CPUDispatcher True'  # the name controller imported is the dispatcher
    assert values == '-2.0 -2.0'  # a name taken before the binding forwards to the same kernel
    assert late == 'CPUDispatcher 3.0'  # after it, numba compiles a new kernel directly
