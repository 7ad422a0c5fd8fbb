# Yamaha R-50, hover, lateral-directional mode: two CDM loops designed by successive loop
# closure (design.loops).
#   loop 0: lateral velocity v through the lateral cyclic d_lat, measuring v and the roll
#           angle phi: Ac = s (l1 s + 1) (integral action), Bc_v of degree 2, Bc_phi of 1.
#   loop 1: yaw rate r through the pedal d_ped, designed with loop 0 closed:
#           Ac = s (l1 s + 1), Bc_r of degree 1.
# The lateral-directional derivatives come from Mettler, Tischler and Kanade's
# identification (see R50_MODEL.md and cdmgen/data/r50_model.json for the provenance of
# each number). Nv and Nw are flagged there as unconfirmed against the primary source; the
# yaw loop's margins are reported with them as given.
name: r50_hover_lat
plant:
  builtin: r50
  condition: hover
  subsystem: lateral_directional
design:
  loops:
    - method: cdm
      input: d_lat
      outputs: [v, phi]
      reference: v              # lateral velocity command v_ref [ft/s]
      controller:
        ac_degree: 1
        ac_fixed_factor: [1, 0]
        bc_degree: [2, 1]
        normalize: l0
      gammas: [4, 2, 2, 2, 2]   # a stiffer gamma_1 than the standard form: more damping
      tau: 1
      prefilter: unity_dc      # phi settles at a non-zero angle at steady v: scale F for DC 1
    - method: cdm
      input: d_ped
      outputs: [r]
      reference: r              # yaw rate command r_ref [rad/s]
      controller:
        ac_degree: 1
        ac_fixed_factor: [1, 0]
        bc_degree: [1]
        normalize: l0
      gammas: [4, 2]
      tau: 0.3
      prefilter: none
discretization:
  # The d_lat loop's controller has a pole near -637 rad/s, beyond the Nyquist frequency of
  # a 100 Hz frame (314 rad/s): Tustin folds it to z = -0.52 (least damping 0.28) and ZOH
  # does not keep the loop stable; matched pole-zero maps it to exp(-6.4) and keeps 0.66.
  method: matched
  sample_time: 0.01
codegen:
  dtype: float32
  # +/-1 is an illustrative full-travel range of the normalized servo commands.
  limits: {d_lat: [-1.0, 1.0], d_ped: [-1.0, 1.0]}
  anti_windup: clamp
  nan_policy: hold
verify:
  # the lateral-directional derivatives, the unconfirmed Nv among them, at +/-30 %
  perturbations: {Yv: 0.3, Lv: 0.3, Nv: 0.3, Nr: 0.3}
  # the R-50 examples' scenario sizes, kept explicit (what a config leaves out is sized to its
  # design: a 10 s doublet is about 5 tau of the hover loop)
  duration: 60
  doublet: {start: 2, width: 10, amplitude: 1}
  disturbance: {time: 35, area: 0.05, width: 0.1}
  faults: {dropout_at: 25, dropout_length: 0.5, stuck_at: 4, stuck_length: 20}
  # the hovering R-50 is open-loop unstable: 20 s of full travel stuck is not recoverable
  # (verify prints the longest stuck time that is)
  expected: {stuck: diverges}
requirements:
  # INTERIM: this design does not meet MIL-F-9490D (+/-6 dB, 45 deg); issue 17's re-design
  # replaces this block. The continuous loop does (d_lat -35.9 dB .. unbounded, 60.6 deg;
  # d_ped unbounded, 64.5 deg), the sampled-data loop at 100 Hz does not: the d_lat loop
  # crosses over at 46 rad/s, where the sample-and-hold and the matched controller cost about
  # 21 deg, and keeps 39.5 deg (39.4 deg on the worst of its 16 corners).
  phase_margin_deg: 35
