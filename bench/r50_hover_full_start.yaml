# The START of bench/bench_tune.py: examples/r50_hover_full.yaml as it was before issue 17
# (its four loops fragile: +1.5 dB and 9.5 deg at d_lon), with the requirements it is tuned to
# and the bounds of the tune. `cdmgen tune bench/r50_hover_full_start.yaml -o OUT.yaml`
# (seed 1, the default 1500 evaluations) gives the loops of examples/r50_hover_full.yaml.
#
# Yamaha R-50, hover: the whole vehicle. One controller (one C module) with four commands,
# d_lon, d_col, d_lat and d_ped, checked and verified on the COUPLED 13-state model.
#
# Each loop is a CDM design on the subsystem of its own axis, the one that keeps the coupling
# that matters for it (design.loops[k].subsystem), and every check is on the coupled model
# with the earlier loops closed (successive closure in the order listed); the last loop's
# figures are the whole loop's.
#   loop 0, d_lon: forward velocity u, on [u, q, theta, a, c]: eq. 20's states with the
#           stabilizer-bar state c (Ac = 0.6439 couples it into the flapping a: without it the
#           paper's d_lon loop keeps a least damping of 0.117) and without w: feeding w back
#           through d_lon couples the lateral flapping into the pitch loop through Zb = -131.
#           Ac = s (l1 s + 1), Bc_u = k1 s + k0, Bc_theta = k4 s^2 + k3 s + k2: a degree-2
#           attitude polynomial, i.e. pitch rate and its derivative.
#   loop 1, d_col: heave velocity w, on [w] (w' = Zw w + Zcol d_col): Ac = s, Bc_w of degree 1.
#   loop 2, d_lat: lateral velocity v, on [v, p, phi, b, d] (with the stabilizer-bar state d),
#           Ac = s (l2 s^2 + l1 s + 1), Bc_v = k1 s + k0, Bc_phi = k4 s^2 + k3 s + k2.
#   loop 3, d_ped: yaw rate r, on [r, r_fb] (with the yaw damper): as in r50_hover_lat.yaml.
# The matching of loops 0 and 2 has a null direction (Bc_u and Bc_theta, Bc_v and Bc_phi
# enter P in linear combination on these subsystems, mostly along the attitude gain k2): it is
# pinned with fixed: {k2: 0}, never resolved by least squares. k2 = 0 also leaves the velocity
# integrators alone at DC, so u, v (and w, r) track their references exactly on any plant.
# tau and the gammas were chosen by a search over the coupled model's least damping (README,
# "The four-axis controller"); on their own subsystems the four loops have least dampings of
# 0.80, 0.79, 0.53 and 0.70; on the coupled model the whole loop has 0.500 (0.531 sampled at
# 100 Hz) and its worst corner of the 64 below 0.417 (sampled). The lateral, yaw and stabilizer-bar derivatives are from the secondary source and
# unconfirmed (Nv and Nw flagged, R50_MODEL.md).
name: r50_hover_full
plant:
  builtin: r50
  condition: hover
  subsystem: full
design:
  loops:
    - input: d_lon
      subsystem: [u, q, theta, a, c]
      outputs: [u, theta]
      reference: u              # forward velocity command u_ref [ft/s]
      controller: {ac_degree: 1, ac_fixed_factor: [1, 0], bc_degree: [1, 2]}
      gammas: [3, 2.5, 2, 2]
      tau: 7
      fixed: {k2: 0}            # the null direction of the matching, pinned
    - input: d_col
      subsystem: [w]
      outputs: [w]
      reference: w              # heave velocity command w_ref [ft/s], positive down
      controller: {ac_degree: 0, ac_fixed_factor: [1, 0], bc_degree: [1]}
      gammas: [2.5]
      tau: 1
    - input: d_lat
      subsystem: [v, p, phi, b, d]
      outputs: [v, phi]
      reference: v              # lateral velocity command v_ref [ft/s]
      controller: {ac_degree: 2, ac_fixed_factor: [1, 0], bc_degree: [1, 2]}
      gammas: [2.5, 3, 2.5, 2, 2]
      tau: 6
      fixed: {k2: 0}            # the null direction of the matching, pinned
    - input: d_ped
      subsystem: [r, r_fb]
      outputs: [r]
      reference: r              # yaw rate command r_ref [rad/s]
      controller: {ac_degree: 1, ac_fixed_factor: [1, 0], bc_degree: [1]}
      gammas: [4, 2]
      tau: 0.3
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
  perturbations: {Mu: 0.3, Lv: 0.3, Yv: 0.3}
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
