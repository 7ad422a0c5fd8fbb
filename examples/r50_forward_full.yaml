# Yamaha R-50 in slow forward flight, u0 = 15 ft/s: a four-axis controller of the structure of
# r50_hover_full.yaml, tuned on the coupled 13-state model at that trim.
#
# APPROXIMATION. The identified forward-flight derivatives of the R-50 are not available here
# (R50_MODEL.md: the 49 ft/s cruise table of the same report could not be obtained). This
# condition is the HOVER derivatives plus the fuselage kinematic coupling of the trim speed
# (v' gains -u0 r, w' gains +u0 q): nothing else about forward flight is modelled, and every
# place that shows this plant says so. u0 = 15 ft/s, under a third of that cruise speed: the
# derivatives change with speed and that change is not in the model, so the lower the speed,
# the less the omission weighs; at 15 ft/s the added terms (15 ft/s per rad/s of pitch or yaw
# rate) are already of the size of the heave and yaw loops' own terms.
# With identified derivatives, set them all under plant.parameters (every one of the model's
# names, see docs/guide/vehicle.md, "Forward flight") and the trim under plant.trim.
#
# The per-axis subsystems below contain neither term (w' += u0 q couples the pitch rate into
# heave, v' -= u0 r the yaw rate into the lateral axis), so the hover loops would design the
# same controller here; on the coupled forward-flight model it keeps its margins (at least
# +/-11.3 dB and 64.5 deg, multi-loop 1.02) but loses damping: 0.424, and 0.370 at the worst
# corner, below the 0.45 and 0.40 asked. So this condition has its own gammas and tau: the
# output of `cdmgen tune bench/r50_forward_full_start.yaml` (the hover loops; seed 1, 1500
# evaluations), the same degrees.
# Sampled at 100 Hz, every other loop closed at each input break:
#   d_lon -12.0 .. +15.8 dB, 69.0 deg; d_col .. +30.8 dB, 69.2 deg; d_lat -13.1 .. +8.5 dB,
#   51.5 deg; d_ped .. +25.3 dB, 98.8 deg; multi-loop input disk margin 0.861; least damping
#   0.451; worst of the 64 corners: +8.45 dB and 50.8 deg (d_lat), damping 0.440.
# What limits it: the least damping (0.451 against 0.45 asked) trades against the lateral
# loop's margins (docs/guide/tune.md). The checks, and verify, are on the coupled
# forward-flight model.
name: r50_forward_full
plant:
  builtin: r50
  condition: hover             # hover derivatives (see the APPROXIMATION above)
  subsystem: full
  trim: {u0: 15}                # forward speed [ft/s]: the kinematic coupling only
design:
  loops:
    - input: d_lon
      subsystem: [u, q, theta, a, c]
      outputs: [u, theta]
      reference: u              # forward velocity command u_ref [ft/s]
      controller: {ac_degree: 2, ac_fixed_factor: [1, 0], bc_degree: [1, 3]}
      gammas: [1.51377, 2.72651, 2.7637, 1.92482, 1.89477, 1.60883]
      tau: 2.78057
      fixed: {k2: 0}            # the null direction of the matching, pinned
    - input: d_col
      subsystem: [w]
      outputs: [w]
      reference: w              # heave velocity command w_ref [ft/s], positive down
      controller: {ac_degree: 0, ac_fixed_factor: [1, 0], bc_degree: [1]}
      gammas: [2.4417]
      tau: 0.382483
    - input: d_lat
      subsystem: [v, p, phi, b, d]
      outputs: [v, phi]
      reference: v              # lateral velocity command v_ref [ft/s]
      controller: {ac_degree: 2, ac_fixed_factor: [1, 0], bc_degree: [1, 3]}
      gammas: [3.11603, 2.91345, 3.0788, 1.68074, 2.48657, 1.69245]
      tau: 5.75062
      fixed: {k2: 0}            # the null direction of the matching, pinned
    - input: d_ped
      subsystem: [r, r_fb]
      outputs: [r]
      reference: r              # yaw rate command r_ref [rad/s]
      controller: {ac_degree: 1, ac_fixed_factor: [1, 0], bc_degree: [1]}
      gammas: [3.73066, 1.95226]
      tau: 0.671349
discretization:
  # matched pole-zero, as r50_hover_full.yaml: every controller pole is kept where it is at
  # 100 Hz (e^{sT})
  method: matched
  sample_time: 0.01             # 100 Hz flight computer frame
codegen:
  dtype: float32
  # +/-1 is an illustrative full-travel range of the normalized servo commands.
  limits: {d_lon: [-1.0, 1.0], d_col: [-1.0, 1.0], d_lat: [-1.0, 1.0], d_ped: [-1.0, 1.0]}
  anti_windup: clamp
  nan_policy: hold
  # the generated reference shaper: every reference limited in magnitude, rate and
  # acceleration, sized from these (illustrative) limits and the sampled-data loop so that
  # the linear loop's commands stay within 80 % of their travel (docs/guide/shaper.md)
  reference_shaper: auto
verify:
  # the R-50 examples' scenario sizes, kept explicit (as r50_hover_lat.yaml)
  duration: 60
  doublet: {start: 2, width: 10, amplitude: 1}
  disturbance: {time: 35, area: 0.05, width: 0.1}
  faults: {dropout_at: 25, dropout_length: 0.5, stuck_at: 4, stuck_length: 20}
  # the hovering R-50 is open-loop unstable: 20 s of full travel stuck is not recoverable
  # (verify prints the longest stuck time that is). The saturation scenario's reference
  # step asks for 3 times the cyclic's travel; the reference shaper keeps the vehicle
  # (without it the coupled vehicle is lost)
  expected: {stuck: diverges}
  # simulated bit for bit on the corners of the three derivatives the worst corner moves most
  perturbations: {Lv: 0.3, Yv: 0.3}
  # and the acceptance grid of issue 10, +/-30 % in Xu, Xa, Mu, Lv, Yv and Nr (64 corners),
  # closed around the sampled coupled model (eigenvalues)
  coupled_perturbations: {Xu: 0.3, Xa: 0.3, Mu: 0.3, Lv: 0.3, Yv: 0.3, Nr: 0.3}
requirements:
  # issue 17's goal for the bundled vehicle: MIL-F-9490D's +/-6 dB and 45 deg at every
  # input break, a multi-loop input disk margin and a least damping, sampled at 100 Hz
  least_damping: 0.45           # the sampled-data closed loop, nominal
  gain_margin_db: 6             # +/-6 dB at every input break, every other loop closed
  phase_margin_deg: 45          # at every input break
  disk_margin: 0.75             # multi-loop input disk margin (guaranteed bound), nominal
  corners:                      # the 64 corners of verify.coupled_perturbations
    least_damping: 0.40
    disk_margin: null           # nominal only (the corners' figure is reported)
tune:
  # what cdmgen tune may change besides every loop's gammas and tau: one more controller
  # degree for the cyclic loops (Ac = s (l2 s^2 + l1 s + 1), an attitude polynomial of
  # degree 3)
  loops:
    d_lon: {ac_degree: [1, 2], bc_degree: [[1, 1], [2, 3]]}
    d_lat: {ac_degree: [2, 2], bc_degree: [[1, 1], [2, 3]]}
