"""
multiagent_ptc: adaptive predefined-time event-triggered consensus of robot arms.

A pure core (:mod:`multiagent_ptc.core`, no rclpy) implements the controller of
Yan et al., "Adaptive Predefined-Time Event-Triggered Consensus Tracking Control for
Robotic Multi-Agent System", IJICS 30(1), 2025; ROS 2 nodes are thin adapters over it.
"""

__version__ = '0.1.0'
