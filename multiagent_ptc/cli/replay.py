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
``multiagent-ptc replay``.

Republish a bag's messages at the recorded pace (the node and its flags:
:mod:`multiagent_ptc.nodes.replay`).
"""

from __future__ import annotations


def register(sub) -> None:
    """
    Add ``replay`` to an argparse subparsers object.

    ``replay BAG [--rate R] [--loop] [--topics T1,T2] [--start S] [--clock] [--wait-subscribers N]
    [--qos-profile-overrides-path FILE]``; its handler is ``args.func(args)``, returning the exit
    code.
    """
    from ..nodes.replay import add_arguments

    sp = sub.add_parser(
        'replay',
        help="republish a bag's messages at the recorded pace",
        description='Republish every message of a bag on its topic, with its type and QoS, '
        'as recorded (raw CDR), paced by the recorded receive times.',
    )
    add_arguments(sp)
    sp.set_defaults(func=run)


def run(args) -> int:
    from ..nodes.replay import cmd_replay

    return cmd_replay(args)
