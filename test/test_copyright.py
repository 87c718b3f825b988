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

import glob
import os

from conftest import NOT_SOURCES
import pytest

# ament_copyright comes with a ROS install (rosdep key ament_copyright) and is not on PyPI; where
# it is missing, test_headers.py checks the same header
main = pytest.importorskip(
    'ament_copyright.main',
    reason='ament_copyright cannot be imported: it is a ROS package (not on PyPI); '
    'test_headers.py checks the headers here',
).main


# slow: it reads every source file of the package (seconds; the project's rule for 'slow')
@pytest.mark.slow
@pytest.mark.copyright
@pytest.mark.linter
def test_copyright():
    # as `ros2 pkg create` generates it, without its skip (every source file has the header) and
    # with the package root's non-sources excluded: ament_copyright excludes files, not folders,
    # and skips folders named with a leading '.' by itself
    excludes = [
        glob.escape(path)
        for name in NOT_SOURCES
        if not name.startswith('.')
        for path in glob.glob(os.path.join(name, '**'), recursive=True)
    ]
    rc = main(argv=['.', 'test', '--exclude', *excludes])
    assert rc == 0, 'Found errors'
