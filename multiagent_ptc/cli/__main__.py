"""``python -m multiagent_ptc.cli``: the same as ``multiagent-ptc``."""

import sys

from . import main

sys.exit(main())
