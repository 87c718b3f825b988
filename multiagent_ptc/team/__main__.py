"""``python -m multiagent_ptc.team SCENARIO [options]``: see :mod:`multiagent_ptc.team.command`."""

import sys

from .command import main

sys.exit(main())
