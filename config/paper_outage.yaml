# The paper's scenario (config/paper.yaml, every value unchanged) with one communication outage:
# a denial of service, the paper's future work (Sec. VI). Semantics: multiagent_ptc/core/outage.py
# (a follower that misses a sample on a cut link holds the last one it received on that link).
#
# Why this outage: every link of the graph is cut during [3.0, 3.5) s. The leader starts at its
# turning point (y_d(3) = [-1, -1], y_d' = 0) and moves 0.29 rad per joint in the 0.5 s, so the
# followers, which hold y_d(3), fall behind by ~0.4 rad (the nominal error is 0.02-0.06 rad) and the
# error at reconnection is a clear step that the controller must absorb. Longer cuts make the step
# larger: at 1 ms the paper's law (beta = 3, no torque limit) diverges after a 1 s cut from t = 3 s
# (a 1.4 rad step), see docs/studies/outage/README.md; this one shows degradation and recovery.
name: paper_outage
description: The paper's scenario with every link cut during [3.0, 3.5) s (hold the last received sample)
graph:
  adjacency: [[0, 0, 0], [1, 0, 0], [2, 0, 0]]   # Sec. V: agents 2 and 3 hear agent 1 (weights 1, 2)
  pinning: [1, 0, 0]      # not given; agent 1 has no follower in-neighbour (d_1 = 0), so it must hear
                          # the leader for eq. (27)'s 1/(d_i + b_i) to exist; matches Fig. 1

arm:
  urdf: two_link.urdf     # packaged: point masses m1 = m2 = 1 kg at d1 = 0.8 m, d2 = 0.7 m (Table 1, eq. 74)
  gravity: 9.8            # Table 1

controller:
  T_rho: 0.2              # Table 1: predefined time [s]
  sigma: 1.0              # Table 1: feedback gain
  l1: 1.0                 # Table 1: l_{i,1}
  l2: 1.0                 # Table 1: l_{i,2}
  alpha: 0.5              # Table 1
  beta: 3.0               # Table 1
  gamma: lemma7           # Lemma 7 (eq. 14) gives gamma = 5.327; Algorithm 1 prints half (docs/paper.md)
  epsilon: 0.1            # not given; the tanh smoothing of eq. (40); 0.1 keeps 0.557 eps (eq. 45) small
                          # without making tanh a sign function at dt = 1 ms
  lambda10: 1.0e-4        # not given; switch of varpi (eq. 28) well below the steady error^2 (~1e-3)
  lambda20: 1.0e-4        # not given; same reasoning for eq. (47)
  n_bar: auto             # not given; the garbled condition read as n_bar >= max(n1, n2)/(1 - rho) = 0.875
  theta0: 0.1             # not given; a small positive initial estimate
  theta_update: implicit  # not given; eq. (51) stepped with its leakage at t_k+1 (one scalar root): theta_hat
                          # stays >= 0 as in continuous time ('euler' reproduces runs made before)

rbf:                      # not given (eq. 10): 11 nodes with centres c*(1,...,1), c evenly on [-2, 2],
  nodes: 11               # width 2: covers the leader's range |y_d| <= 1 and the velocities of the run
  low: -2.0
  high: 2.0
  width: 2.0

trigger:
  type: switching         # eq. (40)
  rule: per_joint         # each joint its own threshold (the componentwise bound of eq. 42); one message
                          # carries the whole tau_i when any joint fires
  rho: 0.2                # not given; 0 < rho < 1; 0.2 enlarges omega by 20 % (eq. 40's 1 + rho)
  n1: 0.5                 # Table 1
  n2: 0.7                 # Table 1
  D: 10.0                 # Table 1
  fixed_threshold: 0.7    # baseline "fixed": |e| >= n2
  relative_delta: 0.2     # baseline "relative": |e| >= rho |tau| + n1
  relative_offset: 0.5
  period_steps: 10        # baseline "periodic": every 10 steps (100 Hz at dt = 1 ms)

leader:                   # Sec. V: y_d = [sin(0.5 pi t), sin(0.5 pi t)]
  amplitude: [1.0, 1.0]
  frequency: [1.5707963267948966, 1.5707963267948966]
  phase: [0.0, 0.0]
  offset: [0.0, 0.0]

disturbance:              # not given (f_dis(t) in eq. 1): 0.5 [sin t, cos t] N m
  amplitude: [0.5, 0.5]
  frequency: [1.0, 1.0]
  phase: [0.0, 1.5707963267948966]
  offset: [0.0, 0.0]

initial:
  q: [0.0, 0.0]           # Sec. V: q0 = [0, 0] for every robot
  dq: [0.0, 0.0]          # not given; at rest

simulation:
  dt: 0.001               # not given; 1 ms, a 1 kHz control rate (stable for these initial states)
  horizon: 10.0           # the paper's figures span 10 s
  integrator: rk4         # not given; classic RK4 for the arm with tau held over each step
  torque_limit: null      # the paper has none
  max_state: 1000.0       # stop as diverged when |q|, |q'| or |theta_hat| exceed this

metrics:
  nu: 0.1                 # tolerance of eq. (66) for the settling time [rad]; agent 3's steady band is
                          # ~0.06 rad (no feed-forward of the leader's velocity), so 0.05 would never settle

outages:                  # not in the paper: [sender, receiver] pairs (1-based, sender 'leader' or a
                          # follower), or 'all' = every a_ij > 0 and every b_i > 0; cut for start <= t_k < end
  - start: 3.0
    end: 3.5
    links: all
