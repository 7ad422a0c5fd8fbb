# A reference shaper with given limits (tests/test_shaper.py): an open-loop unstable
# first-order plant (pole at +1 rad/s), a PI loop, a tight command limit; the reference's
# rate, acceleration and magnitude given (illustrative values, not sized).
name: shaper_given
plant:
  transfer_function: {num: [2], den: [1, -1], input: u, outputs: [y]}
design:
  controller: {ac_degree: 0, ac_fixed_factor: [1, 0], bc_degree: 1}
  gammas: [2.5]
  tau: 1.0
codegen:
  limits: {u: [-1, 1]}
  reference_shaper: {y_ref: {rate: 0.2, accel: 0.5, magnitude: 0.3}}
verify: {duration: 20}
