"""
A team of real node processes from one scenario.

The launcher (:class:`Team`), the ROS-domain policy (:mod:`.domain`), the ``team`` command
(:mod:`.command`), and private networks for tests and benchmarks (:mod:`.netns`,
:mod:`.lossy_net`). Importing this loads no ROS library.
"""

from .domain import fresh_domain, node_env, resolve_domain
from .launcher import Team

__all__ = ['Team', 'fresh_domain', 'node_env', 'resolve_domain']
