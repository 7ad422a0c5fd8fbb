# The LQR beside the four-axis CDM controller (r50_hover_full.yaml): the same plant (the
# coupled 13-state hover model), the same commands, references and subsystems, the same C
# path. Per axis, an LQR with integral action on the tracked velocity (rate) and a
# steady-state Kalman filter for the subsystem's states (flapping and stabilizer bars are not
# measured), designed on that axis's subsystem as the CDM loops are and checked on the coupled
# model with the earlier loops closed. Weights by Bryson's rule as in r50_lqr.yaml (1 ft/s in
# u, v, w; 0.1 rad in theta, phi; 0.5 rad/s in q, p; a command of 0.3), the yaw loop's chosen
# for a settling comparable to the CDM yaw loop.
# cdmgen's LQR drives one command per loop: a centralized LQR over all four commands (one
# gain matrix on the whole state) is not expressible here and is not what this is.
name: r50_hover_full_lqr
plant:
  builtin: r50
  condition: hover
  subsystem: full
design:
  loops:
    - method: lqr
      input: d_lon
      subsystem: [u, q, theta, a, c]
      outputs: [u, q, theta]
      reference: u
      lqr: {q: {u: 1.0, q: 4.0, theta: 100.0}, r: 11.0, qi: 1.0, observer: lqe, process_noise: 1.0, measurement_noise: 0.001}
    - method: lqr
      input: d_col
      subsystem: [w]
      outputs: [w]
      reference: w
      lqr: {q: {w: 1.0}, r: 11.0, qi: 1.0, observer: lqe, process_noise: 1.0, measurement_noise: 0.001}
    - method: lqr
      input: d_lat
      subsystem: [v, p, phi, b, d]
      outputs: [v, p, phi]
      reference: v
      lqr: {q: {v: 1.0, p: 4.0, phi: 100.0}, r: 11.0, qi: 1.0, observer: lqe, process_noise: 1.0, measurement_noise: 0.001}
    - method: lqr
      input: d_ped
      subsystem: [r, r_fb]
      outputs: [r]
      reference: r
      lqr: {q: {r: 1.0}, r: 1.0, qi: 4.0, observer: lqe, process_noise: 1.0, measurement_noise: 0.001}
discretization:
  method: matched
  sample_time: 0.01
codegen:
  dtype: float32
  limits: {d_lon: [-1.0, 1.0], d_col: [-1.0, 1.0], d_lat: [-1.0, 1.0], d_ped: [-1.0, 1.0]}
verify:
  # the R-50 examples' scenario sizes, kept explicit (as r50_hover_lat.yaml)
  duration: 60
  doublet: {start: 2, width: 10, amplitude: 1}
  disturbance: {time: 35, area: 0.05, width: 0.1}
  faults: {dropout_at: 25, dropout_length: 0.5, stuck_at: 4, stuck_length: 20}
  # the hovering R-50 is open-loop unstable: 20 s of full travel stuck is not recoverable
  # (verify prints the longest stuck time that is). And a reference step that holds a cyclic
  # at its limit for 24 s loses the coupled vehicle too: no amplitude of verify's search
  # saturates and recovers (a limitation of the four-axis loop, docs/guide/vehicle.md)
  expected: {stuck: diverges, saturation: diverges}
  perturbations: {Lv: 0.3, Yv: 0.3}
  coupled_perturbations: {Xu: 0.3, Xa: 0.3, Mu: 0.3, Lv: 0.3, Yv: 0.3, Nr: 0.3}
