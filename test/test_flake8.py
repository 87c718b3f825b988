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

import os

from ament_flake8.main import main_with_errors
from conftest import NOT_SOURCES
import pytest


# slow: it reads every source file of the package (seconds; the project's rule for 'slow')
@pytest.mark.slow
@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    # as `ros2 pkg create` generates it (argv=[]: the current folder, the package root), with the
    # root's non-sources excluded; with a '/' a pattern is that one folder to flake8, not every
    # folder of that name
    excludes = [os.path.join(os.curdir, name) for name in NOT_SOURCES]
    rc, errors = main_with_errors(argv=['--exclude', *excludes])
    assert rc == 0, 'Found %d code style errors / warnings:\n' % len(errors) + '\n'.join(errors)
