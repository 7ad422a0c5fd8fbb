# A vehicle that is not in the repo, for `cdmgen tune` (tests/test_tune.py): two masses on
# springs, coupled by a spring kc, each driven by its own force, positions measured. Made-up
# numbers (an illustration, not a model of anything). Each loop is designed on its own mass
# and checked on the coupled plant; the corners move the coupling spring and the dampers.
name: two_masses
plant:
  parameters: {k1: 2.0, k2: 1.0, kc: 1.0, c1: 0.4, c2: 0.3, b2: 0.6}
  state_space:
    states: [x1, v1, x2, v2]
    inputs: [f1, f2]
    outputs: [x1, x2]
    A: [[0, 1, 0, 0],
        ["-(k1 + kc)", "-c1", kc, 0],
        [0, 0, 0, 1],
        [kc, 0, "-(k2 + kc)", "-c2"]]
    B: [[0, 0], [1, 0.2], [0, 0], [0.3, b2]]
    C: [[1, 0, 0, 0], [0, 0, 1, 0]]
design:
  loops:
    - input: f1                # designed on the first mass alone
      subsystem: [x1, v1]
      outputs: [x1]
      reference: x1
      controller: {ac_degree: 1, ac_fixed_factor: [1, 0], bc_degree: 2}
      gammas: [2, 3.5, 4]
      tau: 0.4
    - input: f2                # designed on the second mass alone
      subsystem: [x2, v2]
      outputs: [x2]
      reference: x2
      controller: {ac_degree: 1, ac_fixed_factor: [1, 0], bc_degree: 2}
      gammas: [2.5, 2, 2]
      tau: 1
discretization: {method: tustin, sample_time: 0.05}
codegen: {dtype: float32}
verify:
  perturbations: {kc: 0.3, c1: 0.3, c2: 0.3}
tune:
  loops:
    f2: {tau: [0.5, 10], ac_degree: [1, 2], bc_degree: [[2, 3]]}
