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

"""ament_python package: `colcon build` on a ROS 2 install, or `pip install .` into a venv."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'multiagent_ptc'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    # the URDFs live in one place, inside the Python package: scenarios name them relative to it
    package_data={package_name: ['urdf/*.urdf']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        (
            'share/' + package_name + '/config',
            sorted(glob('config/*.yaml')) + sorted(glob('config/*.xml')),
        ),
    ],
    # Runtime dependencies are declared in package.xml (rosdep) and requirements.txt (pip);
    # listing them here would break console scripts on a ROS install, where they are not pip
    # distributions.
    install_requires=['setuptools'],
    # `colcon test` runs pytest (not unittest) when setup.py names it; the test dependencies
    # themselves are test_depend keys in package.xml (rosdep) and requirements-test.txt (pip)
    tests_require=['pytest'],
    extras_require={
        'test': ['pytest', 'hypothesis', 'rosbags', 'catkin-pkg'],
        # sweeps on a Dask cluster (multiagent_ptc/cluster.py, --scheduler)
        'cluster': ['distributed>=2024.1'],
    },
    zip_safe=False,
    maintainer='multiagent_ptc maintainers',
    maintainer_email='maintainers@multiagent-ptc.invalid',
    description='Adaptive predefined-time event-triggered consensus of robot arms (ROS 2)',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [
            'multiagent-ptc = multiagent_ptc.cli:main',
            'leader = multiagent_ptc.nodes.leader:main',
            'follower = multiagent_ptc.nodes.follower:main',
            'follower_host = multiagent_ptc.nodes.host:main',
            'recorder = multiagent_ptc.nodes.recorder:main',
            'team = multiagent_ptc.team.command:main',
        ],
    },
)
