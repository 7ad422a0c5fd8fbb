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
  perturbations: {Lv: 0.3, Yv: 0.3}
  # and the acceptance grid of issue 10, +/-30 % in Xu, Xa, Mu, Lv, Yv and Nr (64 corners),
  # closed around the sampled coupled model (eigenvalues)
  coupled_perturbations: {Xu: 0.3, Xa: 0.3, Mu: 0.3, Lv: 0.3, Yv: 0.3, Nr: 0.3}
requirements:
  # INTERIM: this design does not meet MIL-F-9490D (+/-6 dB, 45 deg); issue 17's re-design
  # replaces this block. What it keeps today, the sampled-data loop at 100 Hz (the continuous
  # loop is within 0.3 dB and 0.5 deg of it), nominal / worst of the 64 corners: d_lon
  # -5.8 .. +1.5 dB / -3.5 .. +1.4 dB and 9.6 / 8.9 deg; d_lat -10.4 .. +3.9 dB / -6.9 .. +3.9
  # dB and 22.1 / 20.8 deg (cdmgen verify prints them all). This block holds it there.
  gain_margin_db: [-3, 1.3]
  phase_margin_deg: 8
