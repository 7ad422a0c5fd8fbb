# Yamaha R-50: the hybrid supervisor of the seed. One C module (r50_mission.c) holds three
# four-axis controllers (d_lon, d_col, d_lat, d_ped) and the mode logic that switches them:
#
#   mode 0  hover       the hover condition's controller (r50_hover_full.yaml)
#   mode 1  forward     the forward-flight condition's controller (r50_forward_full.yaml), fed
#                       the deviations from its trim (u - 15 ft/s, u_ref - 15 ft/s)
#   mode 2  hover_q     the theta-failure mode of hover: the d_lon loop on pitch rate q
#                       instead of the pitch angle theta (Bc_q = k4 s^2 + k3 s + k2 is
#                       Bc_theta = k5 s^3 + k4 s^2 + k3 s with k2 = 0 written on q = s theta:
#                       the same loop polynomial, the same gammas and tau, without the theta
#                       sensor)
#   mode 3  forward_q   the theta-failure mode of forward flight (the same q loop, fed the
#                       forward trim's deviations)
#
# Transitions (dwell in 10 ms steps; hysteresis by separate thresholds up and down):
#   hover -> forward      when u > 10 ft/s for 0.5 s
#   forward -> hover      when u < 5 ft/s for 0.5 s
#   hover -> hover_q, forward -> forward_q  when theta is not finite for 5 steps (priority 0:
#                         before the speed switch)
#   hover_q -> hover, forward_q -> forward  when theta is finite again for 1 s
# A degraded mode stays in its condition until theta recovers (no speed switch while
# degraded: the supervisor's designer keeps the mode logic small, as ArduPilot's maintainers
# advise).
# A corrupted mode value falls to the safe mode, hover (stable on the forward-flight plant
# too: r50_forward_full.yaml says what the hover loops keep there).
#
# Each condition's loops are tuned to the requirements below on its own coupled model
# (`cdmgen tune`, issue 17): r50_hover_full.yaml's loops in hover, r50_forward_full.yaml's at
# 15 ft/s (the hover loops lose damping there: 0.424). Every mode keeps at least +/-6 dB and
# 45 deg at every input break, nominal and at the 64 corners (hover: +/-11.3 dB, 59.2 deg;
# forward: +/-8.45 dB, 50.8 deg), a multi-loop input disk margin of at least 0.86 and a least
# damping of at least 0.45 (corners 0.44): `cdmgen verify` checks every mode's requirements.
#
# APPROXIMATION, as r50_forward_full.yaml: the forward-flight condition is the hover
# derivatives plus the kinematic coupling of the trim speed (R50_MODEL.md).
name: r50_mission
conditions:
  hover:
    plant: {builtin: r50, condition: hover, subsystem: full}
    design:
      loops:                        # r50_hover_full.yaml's four loops
        - &lon_theta
          input: d_lon
          subsystem: [u, q, theta, a, c]
          outputs: [u, theta]
          reference: u              # forward velocity command u_ref [ft/s]
          controller: {ac_degree: 2, ac_fixed_factor: [1, 0], bc_degree: [1, 3]}
          gammas: &lon_gammas [2.20124, 2.81083, 5.05626, 1.59147, 2.32037, 1.74964]
          tau: &lon_tau 5.7474
          fixed: {k2: 0}            # the null direction of the matching, pinned
        - &col
          input: d_col
          subsystem: [w]
          outputs: [w]
          reference: w              # heave velocity command w_ref [ft/s], positive down
          controller: {ac_degree: 0, ac_fixed_factor: [1, 0], bc_degree: [1]}
          gammas: [1.91748]
          tau: 0.622691
        - &lat
          input: d_lat
          subsystem: [v, p, phi, b, d]
          outputs: [v, phi]
          reference: v              # lateral velocity command v_ref [ft/s]
          controller: {ac_degree: 2, ac_fixed_factor: [1, 0], bc_degree: [1, 3]}
          gammas: [3.61477, 2.81809, 2.34263, 2.22246, 1.83013, 1.51194]
          tau: 5.27122
          fixed: {k2: 0}            # the null direction of the matching, pinned
        - &ped
          input: d_ped
          subsystem: [r, r_fb]
          outputs: [r]
          reference: r              # yaw rate command r_ref [rad/s]
          controller: {ac_degree: 1, ac_fixed_factor: [1, 0], bc_degree: [1]}
          gammas: [1.80189, 3.00381]
          tau: 0.505797
  forward:
    # hover derivatives plus the kinematic coupling of u0 = 15 ft/s (the APPROXIMATION above)
    plant: {builtin: r50, condition: hover, subsystem: full, trim: {u0: 15}}
    design:
      loops:                        # r50_forward_full.yaml's four loops
        - &lon_theta_f
          input: d_lon
          subsystem: [u, q, theta, a, c]
          outputs: [u, theta]
          reference: u
          controller: {ac_degree: 2, ac_fixed_factor: [1, 0], bc_degree: [1, 3]}
          gammas: &lon_gammas_f [1.51377, 2.72651, 2.7637, 1.92482, 1.89477, 1.60883]
          tau: &lon_tau_f 2.78057
          fixed: {k2: 0}
        - &col_f
          input: d_col
          subsystem: [w]
          outputs: [w]
          reference: w
          controller: {ac_degree: 0, ac_fixed_factor: [1, 0], bc_degree: [1]}
          gammas: [2.4417]
          tau: 0.382483
        - &lat_f
          input: d_lat
          subsystem: [v, p, phi, b, d]
          outputs: [v, phi]
          reference: v
          controller: {ac_degree: 2, ac_fixed_factor: [1, 0], bc_degree: [1, 3]}
          gammas: [3.11603, 2.91345, 3.0788, 1.68074, 2.48657, 1.69245]
          tau: 5.75062
          fixed: {k2: 0}
        - &ped_f
          input: d_ped
          subsystem: [r, r_fb]
          outputs: [r]
          reference: r
          controller: {ac_degree: 1, ac_fixed_factor: [1, 0], bc_degree: [1]}
          gammas: [3.73066, 1.95226]
          tau: 0.671349
supervisor:
  modes:
    - {name: hover, condition: hover}
    - {name: forward, condition: forward}
    - name: hover_q
      condition: hover
      design:
        loops: [{input: d_lon, subsystem: [u, q, theta, a, c],
                 outputs: [u, q],            # pitch rate in place of theta
                 reference: u,
                 controller: {ac_degree: 2, ac_fixed_factor: [1, 0], bc_degree: [1, 2]},
                 gammas: *lon_gammas, tau: *lon_tau},
                *col, *lat, *ped]
    - name: forward_q
      condition: forward
      design:
        loops: [{input: d_lon, subsystem: [u, q, theta, a, c],
                 outputs: [u, q],
                 reference: u,
                 controller: {ac_degree: 2, ac_fixed_factor: [1, 0], bc_degree: [1, 2]},
                 gammas: *lon_gammas_f, tau: *lon_tau_f},
                *col_f, *lat_f, *ped_f]
  initial: hover
  safe: hover
  transitions:
    # hysteresis: up above 10 ft/s, down below 5 ft/s, each held for 0.5 s
    - {from: hover, to: forward, guard: {signal: u, above: 10}, dwell: 50, priority: 1}
    - {from: forward, to: hover, guard: {signal: u, below: 5}, dwell: 50, priority: 1}
    # a theta sensor that reads NaN or +/-Inf for 5 frames: the q loop (before any speed
    # switch); back when theta has read finite values for 1 s
    - {from: hover, to: hover_q, guard: {nonfinite: theta}, dwell: 5, priority: 0}
    - {from: hover_q, to: hover, guard: {finite: theta}, dwell: 100}
    - {from: forward, to: forward_q, guard: {nonfinite: theta}, dwell: 5, priority: 0}
    - {from: forward_q, to: forward, guard: {finite: theta}, dwell: 100}
  mission:
    # What cdmgen verify flies (15,500 steps of 10 ms): the nonlinear 6-DOF R-50
    # (cdmgen/plant/sixdof.py: rigid-body nonlinear, linear aerodynamics about hover) with
    # the servos, sensors and moderate turbulence of verify below. Hover, accelerate to
    # 15 ft/s, cruise, a 120 deg turn right in forward flight and a 120 deg turn back left
    # (yaw-rate reference r_ref, a trapezoid), cruise, decelerate, hover; theta reads NaN
    # for 2 s in the first hover and for 3 s in the first cruise (the q-loop modes).
    plant: nonlinear
    phases:
      - {name: hover, duration: 10}
      - {name: accelerate, duration: 20, speed: 15}
      - {name: cruise, duration: 15}
      - {name: turn, duration: 30, turn: 120, ramp: 5}
      - {name: cruise_turned, duration: 10}
      - {name: turn_back, duration: 30, turn: -120, ramp: 5}
      - {name: cruise_back, duration: 10}
      - {name: decelerate, duration: 20, speed: 0}
      - {name: hover_again, duration: 10}
    failures:
      - {signal: theta, phase: hover, at: 3, length: 2}
      - {signal: theta, phase: cruise, at: 5, length: 3}
    # What the flight must stay within (verify fails when it leaves it). ASSUMPTIONS, stated
    # for this example (no R-50 flight-envelope data in the identified model): phi and theta
    # within 30 deg (ArduPilot's default ANGLE_MAX), no command at a limit for more than
    # 0.5 s in a row, each turn within 30 deg of its heading change: the d_ped loop tracks
    # the yaw rate r_ref, not a heading (the 13-state model has none), so gusts yaw the
    # vehicle (Nv, the weathercock derivative) and the heading drifts (by up to 25 deg over
    # a turn in these gusts). The end within 5 % of the cruise speed (0.75 ft/s).
    envelope:
      max_abs: {phi: 0.5236, theta: 0.5236}
      pinned: 0.5
      heading_error: 30
      end_speed_share: 0.05
discretization:
  # matched pole-zero, as r50_hover_full.yaml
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
  # the per-mode scenarios: as r50_hover_full.yaml
  duration: 60
  doublet: {start: 2, width: 10, amplitude: 1}
  disturbance: {time: 35, area: 0.05, width: 0.1}
  faults: {dropout_at: 25, dropout_length: 0.5, stuck_at: 4, stuck_length: 20}
  expected: {stuck: diverges}
  perturbations: {Mu: 0.3, Lv: 0.3, Yv: 0.3}
  coupled_perturbations: {Xu: 0.3, Xa: 0.3, Mu: 0.3, Lv: 0.3, Yv: 0.3, Nr: 0.3}
  # The plant side of the mission and of the per-mode scenarios (verify.actuators / sensors /
  # turbulence). ASSUMPTIONS, illustrative, as r50_hover_full.yaml (no servo or sensor data
  # in the identified model): a hobby-class servo on every command (60 rad/s, damping 0.7,
  # 10 normalized units/s; ArduPilot's SITL likewise simulates servos it has no data for),
  # GPS-class velocity noise, attitude one frame late with 0.0005 rad of noise, and moderate
  # Dryden turbulence (MIL-F-8785C low altitude, W20 = 30 kt, at 50 ft: sigma_u 9.3 ft/s),
  # seeded as r50_hover_full. On seeds 1 to 4 besides 18 the reference flight stays within
  # the envelope too (|theta| at most 0.12 rad, |phi| 0.20 rad, each turn within 21 deg, the
  # end within 0.6 ft/s); the Monte Carlo of the mission says what fraction of draws does
  # (cdmgen report: 1,000 missions, 79.7 % within the envelope; 173 end more than 0.75 ft/s
  # off their final speed in the gusts, 27 turn more than 30 deg off, 3 both).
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
  turbulence: {model: dryden, intensity: moderate, seed: 18}
requirements:
  # every mode: issue 17's goal for the bundled vehicle, MIL-F-9490D's +/-6 dB and 45 deg
  # at every input break, a multi-loop input disk margin and a least damping, sampled at
  # 100 Hz
  least_damping: 0.45           # the sampled-data closed loop, nominal
  gain_margin_db: 6             # +/-6 dB at every input break, every other loop closed
  phase_margin_deg: 45          # at every input break
  disk_margin: 0.75             # multi-loop input disk margin (guaranteed bound), nominal
  corners:                      # the 64 corners of verify.coupled_perturbations
    least_damping: 0.40
    disk_margin: null           # nominal only (the corners' figure is reported)
