"""
The pure core: no rclpy import anywhere below this package.

Modules, one concept each: :mod:`.scenario` (load and validate a scenario file),
:mod:`.graph` (A, B, L, reachability, Lemma 1), :mod:`.arm` (Pinocchio plant),
:mod:`.predefined_time` (gamma, varpi, sig), :mod:`.rbf` (eq. 10), :mod:`.controller`
(eqs. 16, 27, 40, 46, 51), :mod:`.triggers` (eq. 40 and baselines), :mod:`.signals`
(leader reference, disturbance), :mod:`.agent` (one step of a batch of agents),
:mod:`.simulator` (the in-process team), :mod:`.metrics`, :mod:`.inputs` (the checks a
follower applies to every received message), :mod:`.outage` (communication outages: which link
is cut at which step, and the hold rule).
"""
