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

from ament_pep257.main import main
from conftest import NOT_SOURCES
import pytest


# slow: it reads every source file of the package (seconds; the project's rule for 'slow')
@pytest.mark.slow
@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    # as `ros2 pkg create` generates it, with the package root's non-sources excluded
    rc = main(argv=['.', 'test', '--exclude', *NOT_SOURCES])
    assert rc == 0, 'Found code style errors / warnings'
