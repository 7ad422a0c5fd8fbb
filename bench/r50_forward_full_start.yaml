# A START of bench/bench_tune.py: examples/r50_forward_full.yaml with the hover loops of
# examples/r50_hover_full.yaml (the forward condition's design before it was tuned on its own
# plant: those loops keep their margins at 15 ft/s but only 0.424 of damping, 0.370 at the worst
# corner). `cdmgen tune bench/r50_forward_full_start.yaml -o OUT.yaml` (seed 1, the default 1500
# evaluations) gives the loops of examples/r50_forward_full.yaml.
#
# Yamaha R-50 in slow forward flight, u0 = 15 ft/s: the four-axis controller of
# r50_hover_full.yaml on the coupled 13-state model at that trim.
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
# names, see README "Forward flight") and the trim under plant.trim.
#
# The per-axis subsystems below contain neither term (w' += u0 q couples the pitch rate into
# heave, v' -= u0 r the yaw rate into the lateral axis), so the four designs equal the hover
# ones; the checks, and verify, are on the coupled forward-flight model.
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
      gammas: [2.20124, 2.81083, 5.05626, 1.59147, 2.32037, 1.74964]
      tau: 5.7474
      fixed: {k2: 0}            # the null direction of the matching, pinned
    - input: d_col
      subsystem: [w]
      outputs: [w]
      reference: w              # heave velocity command w_ref [ft/s], positive down
      controller: {ac_degree: 0, ac_fixed_factor: [1, 0], bc_degree: [1]}
      gammas: [1.91748]
      tau: 0.622691
    - input: d_lat
      subsystem: [v, p, phi, b, d]
      outputs: [v, phi]
      reference: v              # lateral velocity command v_ref [ft/s]
      controller: {ac_degree: 2, ac_fixed_factor: [1, 0], bc_degree: [1, 3]}
      gammas: [3.61477, 2.81809, 2.34263, 2.22246, 1.83013, 1.51194]
      tau: 5.27122
      fixed: {k2: 0}            # the null direction of the matching, pinned
    - input: d_ped
      subsystem: [r, r_fb]
      outputs: [r]
      reference: r              # yaw rate command r_ref [rad/s]
      controller: {ac_degree: 1, ac_fixed_factor: [1, 0], bc_degree: [1]}
      gammas: [1.80189, 3.00381]
      tau: 0.505797
discretization:
  # matched pole-zero, as r50_hover_lat.yaml: the d_ped controller's pole near -67 rad/s is
  # kept where it is at 100 Hz
  method: matched
  sample_time: 0.01             # 100 Hz flight computer frame
codegen:
  dtype: float32
  # +/-1 is an illustrative full-travel range of the normalized servo commands.
  limits: {d_lon: [-1.0, 1.0], d_col: [-1.0, 1.0], d_lat: [-1.0, 1.0], d_ped: [-1.0, 1.0]}
  anti_windup: clamp
  nan_policy: hold
verify:
  # the R-50 examples' scenario sizes, kept explicit (as r50_hover_lat.yaml)
  duration: 60
  doublet: {start: 2, width: 10, amplitude: 1}
  disturbance: {time: 35, area: 0.05, width: 0.1}
  faults: {dropout_at: 25, dropout_length: 0.5, stuck_at: 4, stuck_length: 20}
  # the hovering R-50 is open-loop unstable: 20 s of full travel stuck is not recoverable
  # (verify prints the longest stuck time that is). And a reference step that holds a cyclic
  # at its limit for 24 s loses the coupled vehicle too: no amplitude of verify's search
  # saturates and recovers (a limitation of the four-axis loop, README "What limits it")
  expected: {stuck: diverges, saturation: diverges}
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
