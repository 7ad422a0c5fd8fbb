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
#           Ac = s (l2 s^2 + l1 s + 1), Bc_u = k1 s + k0, Bc_theta = k5 s^3 + k4 s^2 + k3 s
#           + k2: a degree-3 attitude polynomial (pitch rate and its first two derivatives).
#   loop 1, d_col: heave velocity w, on [w] (w' = Zw w + Zcol d_col): Ac = s, Bc_w of degree 1.
#   loop 2, d_lat: lateral velocity v, on [v, p, phi, b, d] (with the stabilizer-bar state d),
#           Ac = s (l2 s^2 + l1 s + 1), Bc_v = k1 s + k0, Bc_phi of degree 3 as for d_lon.
#   loop 3, d_ped: yaw rate r, on [r, r_fb] (with the yaw damper): Ac = s (l1 s + 1), Bc_r of
#           degree 1.
# The matching of loops 0 and 2 has a null direction (Bc_u and Bc_theta, Bc_v and Bc_phi
# enter P in linear combination on these subsystems, mostly along the attitude gain k2): it is
# pinned with fixed: {k2: 0}, never resolved by least squares. k2 = 0 also leaves the velocity
# integrators alone at DC, so u, v (and w, r) track their references exactly on any plant.
#
# Designed to the requirements below (issue 17): the gammas, tau and degrees are the output of
# `cdmgen tune bench/r50_hover_full_start.yaml` (seed 1, 1500 evaluations) from the design of
# before (+1.5 dB and 9.5 deg at d_lon, +3.9 dB and 21.5 deg at d_lat, a multi-loop disk
# margin of 0.137: bench/r50_hover_full_start.yaml keeps it). Far from Manabe's standard form,
# with one more controller degree on both cyclic loops. Sampled at 100 Hz (the ZOH coupled
# model, the controller as float32 rounds it), every other loop closed at each input break:
#   d_lon -13.2 .. +16.3 dB, 80.6 deg; d_col .. +38.2 dB, 66.8 deg; d_lat -18.7 .. +18.7 dB,
#   60.0 deg; d_ped .. +25.2 dB, 60.4 deg; multi-loop input disk margin 1.02 (guaranteed
#   bound); least damping 0.507 (0.496 continuous);
#   worst of the 64 corners below: +/-11.3 dB (d_lon), 59.2 deg (d_ped), damping 0.452.
# On their own subsystems the four loops have least dampings of 0.56, 0.69, 0.37 and 0.51: the
# subsystem figures say little; the coupled ones are the design. What limits it: see
# docs/guide/tune.md. The lateral, yaw and stabilizer-bar derivatives are from the secondary
# source and unconfirmed (Nv and Nw flagged, R50_MODEL.md).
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
  # matched pole-zero, as r50_hover_lat.yaml: every controller pole is kept where it is at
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
  # the d_lon servo stuck at full travel for 2 s: the hovering R-50 is open-loop unstable,
  # and verify finds 2.25 s the longest it recovers from (2 s without anti-windup), with
  # the servos, sensors and gusts below, against the same flight without the fault; 20 s
  # stuck is lost by any controller. The saturation scenario's reference step asks for 3
  # times the cyclic's travel; the reference shaper keeps the vehicle (without it the
  # coupled vehicle is lost). No scenario diverges.
  faults: {dropout_at: 25, dropout_length: 0.5, stuck_at: 4, stuck_length: 2}
  # simulated bit for bit on the corners of the three derivatives the worst corner moves most
  perturbations: {Mu: 0.3, Lv: 0.3, Yv: 0.3}
  # and the acceptance grid of issue 10, +/-30 % in Xu, Xa, Mu, Lv, Yv and Nr (64 corners),
  # closed around the sampled coupled model (eigenvalues)
  coupled_perturbations: {Xu: 0.3, Xa: 0.3, Mu: 0.3, Lv: 0.3, Yv: 0.3, Nr: 0.3}
  # The plant side of every closed loop (verify.actuators / sensors / turbulence). ASSUMPTIONS,
  # illustrative, not R-50 data (the identified model has no servo or sensor data): a
  # hobby-class digital servo on every command, second order at 60 rad/s, damping 0.7, and a
  # rate of 10 normalized units/s (full travel in 0.2 s); ArduPilot's SITL likewise simulates
  # servo lag by a servo rate limit (SIM_SERVO_SPEED). Sensors: GPS-class velocity noise,
  # an attitude estimate one frame (10 ms) late with 0.0005 rad of noise (the loops
  # differentiate theta and phi, Bc = k4 s^2 + ..., so attitude noise drives the cyclics
  # directly), and light Dryden turbulence. With these
  # servos the loop still tolerates about 25 ms more delay on every command (verify prints
  # the tolerance of the ideal loop: 29 rad/s, 49 ms).
  actuators:
    d_lon: {bandwidth: 60, damping: 0.7, rate_limit: 10}
    d_col: {bandwidth: 60, damping: 0.7, rate_limit: 10}
    d_lat: {bandwidth: 60, damping: 0.7, rate_limit: 10}
    d_ped: {bandwidth: 60, damping: 0.7, rate_limit: 10}
  sensors:
    u: {noise_std: 0.1}
    v: {noise_std: 0.1}
    w: {noise_std: 0.1}
    theta: {delay: 0.01, noise_std: 0.0005}
    phi: {delay: 0.01, noise_std: 0.0005}
    r: {noise_std: 0.005}
  turbulence: {model: dryden, intensity: light, seed: 18}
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
report:
  # the LQR + Kalman design on the same coupled plant, shown beside it by `cdmgen report`
  # (paths relative to this file; --no-compare leaves it out)
  compare: [r50_hover_full_lqr.yaml]
