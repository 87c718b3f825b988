# The practical controller: the paper's scenario (config/paper.yaml) on an arm with a fixed 1 kHz
# control period and a 200 N m torque limit, with the options beyond the paper that make it work
# there (docs/paper.md, "Beyond the paper"; measured in docs/studies/practical/). Every other value
# is the paper's, for the reasons given in config/paper.yaml.
name: practical
description: The paper's team with the practical options (velocity feed-forward, gravity compensation, bounded beta-term, torque scaling)

graph:
  adjacency: [[0, 0, 0], [1, 0, 0], [2, 0, 0]]
  pinning: [1, 0, 0]

arm:
  urdf: two_link.urdf
  gravity: 9.8

controller:
  T_rho: 0.2
  sigma: 1.0
  l1: 1.0
  l2: 1.0
  alpha: 0.5
  beta: 3.0
  gamma: lemma7
  epsilon: 0.1
  lambda10: 1.0e-4
  lambda20: 1.0e-4
  n_bar: auto
  theta0: 0.1
  theta_update: implicit      # eq. (51) with its leakage at t_k+1: theta_hat >= 0, stable for any dt
  nbar_term: scalar
  velocity_feedforward: true  # alpha_{i,1} + (sum_j a_ij q_j' + b_i y_d')/(d_i + b_i): only what i hears
  gravity_compensation: true  # omega_i + G_i(q_i) of the controller's model (the URDF's arm)
  beta_region: torque_limit   # the beta-term stops growing where eq. (46) alone asks for the limit
  torque_scaling: true        # omega_i scaled into the limit as a vector (its direction kept)

rbf:
  nodes: 11
  low: -2.0
  high: 2.0
  width: 2.0

trigger:
  type: switching
  rule: per_joint
  rho: 0.2
  n1: 0.5
  n2: 0.7
  D: 10.0
  fixed_threshold: 0.7
  relative_delta: 0.2
  relative_offset: 0.5
  period_steps: 10

leader:
  amplitude: [1.0, 1.0]
  frequency: [1.5707963267948966, 1.5707963267948966]
  phase: [0.0, 0.0]
  offset: [0.0, 0.0]

disturbance:
  amplitude: [0.5, 0.5]
  frequency: [1.0, 1.0]
  phase: [0.0, 1.5707963267948966]
  offset: [0.0, 0.0]

initial:
  q: [0.0, 0.0]
  dq: [0.0, 0.0]

simulation:
  dt: 0.001
  horizon: 10.0
  integrator: rk4
  torque_limit: 200.0         # a real arm's bound (the paper has none)
  max_state: 1000.0

metrics:
  nu: 0.05                    # the practical band is ~0.001-0.01 rad, well inside 0.05
