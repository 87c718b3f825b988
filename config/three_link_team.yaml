# A team beyond the paper: five three-link arms (packaged three_link.urdf) on a directed graph.
# Agent 1 hears the leader; 2 and 3 hear 1; 4 hears 2; 5 hears 2 and 3 (two in-neighbours).
# Controller, trigger, RBF and step are the paper scenario's (config/paper.yaml, with its reasons);
# the leader and the disturbance have three joints.
name: three_link_team
description: Five three-link arms on a directed graph with a cycle-free spanning tree from the leader
graph:
  adjacency:
  - [0, 0, 0, 0, 0]
  - [1, 0, 0, 0, 0]
  - [1, 0, 0, 0, 0]
  - [0, 1, 0, 0, 0]
  - [0, 1, 1, 0, 0]
  pinning: [1, 0, 0, 0, 0]
arm: {urdf: three_link.urdf, gravity: 9.8}
controller: {T_rho: 0.2, sigma: 1.0, l1: 1.0, l2: 1.0, alpha: 0.5, beta: 3.0, gamma: lemma7, epsilon: 0.1, lambda10: 0.0001,
  lambda20: 0.0001, n_bar: auto, theta0: 0.1,
  theta_update: implicit}
rbf: {nodes: 11, low: -2.0, high: 2.0, width: 2.0}
trigger: {type: switching, rule: per_joint, rho: 0.2, n1: 0.5, n2: 0.7, D: 10.0, fixed_threshold: 0.7, relative_delta: 0.2,
  relative_offset: 0.5, period_steps: 10}
leader:
  amplitude: [1.0, 0.5, 0.3]
  frequency: [1.5707963267948966, 1.5707963267948966, 1.5707963267948966]
  phase: [0.0, 0.0, 0.0]
  offset: [0.0, 0.0, 0.0]
disturbance:
  amplitude: [0.5, 0.3, 0.2]
  frequency: [1.0, 1.0, 1.0]
  phase: [0.0, 1.5707963267948966, 0.0]
  offset: [0.0, 0.0, 0.0]
initial:
  q: [0.0, 0.0, 0.0]
  dq: [0.0, 0.0, 0.0]
simulation: {dt: 0.001, horizon: 10.0, integrator: rk4, torque_limit: null, max_state: 1000.0}
metrics: {nu: 0.1}
