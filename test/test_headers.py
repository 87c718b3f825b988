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
Every source file of the package carries the copyright and Apache-2.0 license header.

The header is ament_copyright's apache2 template (ament_lint, ament_copyright/template/
apache2_header.txt) under the copyright line; test_copyright.py checks it with ament_copyright
itself on a ROS install, this test everywhere: the Python files of the package root, and the shell
scripts in scripts/ and .ci/.
"""

import os
import re

from conftest import NOT_SOURCES, REPO

COPYRIGHT = re.compile(r'# Copyright \d{4}(-\d{4})? The multiagent_ptc Authors\n')
LICENSE = """#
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
SHELL = re.compile(r'#!\S*(/|env +)(ba|da|z)?sh\b')
SCRIPT_DIRS = ('scripts', '.ci')


def has_header(text: str) -> bool:
    """Tell whether the header opens ``text``, after a shebang or coding line and blank lines."""
    lines = text.splitlines(keepends=True)
    while lines and (lines[0].startswith('#!') or re.match(r'#.*coding[:=]', lines[0])):
        lines.pop(0)
    while lines and not lines[0].strip():
        lines.pop(0)
    return bool(lines) and bool(COPYRIGHT.fullmatch(lines[0])) and ''.join(lines[1:13]) == LICENSE


def sources() -> list[str]:
    """Return the package root's Python files and the shell scripts of ``SCRIPT_DIRS``."""
    found = []
    for root, dirs, files in os.walk(REPO):
        top = root == REPO
        dirs[:] = [
            d
            for d in dirs
            if (top and d in SCRIPT_DIRS) or not (d[0] in '._' or (top and d in NOT_SOURCES))
        ]
        in_scripts = os.path.relpath(root, REPO).split(os.sep)[0] in SCRIPT_DIRS
        for name in files:
            path = os.path.join(root, name)
            if name.endswith('.py'):
                found.append(path)
            elif in_scripts:
                with open(path, 'rb') as f:
                    if SHELL.match(f.readline().decode('utf-8', 'replace')):
                        found.append(path)
    return sorted(found)


def test_every_source_file_has_the_header():
    files = sources()
    rel = {os.path.relpath(f, REPO) for f in files}
    assert {'setup.py', 'test/test_headers.py', 'scripts/launch_team.sh', '.ci/run'} <= rel
    missing = []
    for path in files:
        with open(path, encoding='utf-8') as f:
            if not has_header(f.read()):
                missing.append(os.path.relpath(path, REPO))
    assert not missing, f'files without the copyright and license header: {missing}'


def test_the_check_rejects_a_missing_or_changed_header():
    with open(__file__, encoding='utf-8') as f:
        good = f.read()
    assert has_header(good)
    assert has_header('#!/usr/bin/env bash\n\n' + good)
    assert not has_header('"""No header."""\n')
    assert not has_header(good.replace('Version 2.0', 'Version 3.0', 1))
    assert not has_header(good.replace('The multiagent_ptc Authors', 'Someone else', 1))
