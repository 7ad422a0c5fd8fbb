# tests/cases/supervisor_lon.yaml with the reference shaper (codegen.reference_shaper: auto,
# sized per mode): each mode's controller shapes u_ref, and a switch hands the outgoing
# mode's shaper state over (tests/test_supervisor_wcet_pil.py: the reset walks' NaN first
# guess reached through it, as in examples/r50_mission.yaml).
name: sup_shaped
conditions:
  hover:
    plant: {builtin: r50, condition: hover, subsystem: longitudinal_vertical}
    design: &theta
      input: d_lon
      outputs: [u, theta, w]
      reference: u
      controller: {ac_degree: 0, ac_fixed_factor: [1, 0], bc_degree: [1, 1, 0]}
      gammas: [2.5, 2, 2, 2, 2]
      tau: 1.7970930705234418
  forward:
    plant: {builtin: r50, condition: hover, subsystem: longitudinal_vertical, trim: {u0: 15}}
    design: *theta
supervisor:
  modes:
    - {name: hover, condition: hover}
    - {name: forward, condition: forward}
    - name: hover_q
      condition: hover
      design: &q
        input: d_lon
        outputs: [u, q, w]
        reference: u
        controller: {ac_degree: 0, ac_fixed_factor: [1, 0], bc_degree: [1, 1, 0]}
        gammas: [2.5, 2, 2, 2, 2]
        tau: 1.7970930705234418
    - {name: forward_q, condition: forward, design: *q}
  initial: hover
  safe: hover
  transitions:
    - {from: hover, to: forward, guard: {signal: u, above: 10}, dwell: 20, priority: 1}
    - {from: forward, to: hover, guard: {signal: u, below: 5}, dwell: 20, priority: 1}
    - {from: hover, to: hover_q, guard: {nonfinite: theta}, dwell: 3}
    - {from: hover_q, to: hover, guard: {finite: theta}, dwell: 30}
    - {from: forward, to: forward_q, guard: {nonfinite: theta}, dwell: 3}
    - {from: forward_q, to: forward, guard: {finite: theta}, dwell: 30}
  mission:
    speed: 15
    hover: 5
    ramp: 10
    cruise: 15
    failures:
      - {signal: theta, phase: hover, at: 1, length: 1}
      - {signal: theta, phase: cruise, at: 5, length: 2}
discretization: {method: tustin, sample_time: 0.01}
codegen:
  dtype: float32
  limits: {d_lon: [-1.0, 1.0]}
  anti_windup: clamp
  nan_policy: hold
  reference_shaper: auto
verify: {duration: 8, doublet: {start: 1, width: 3, amplitude: 1}}
