# Test arm (issue 11 item 3): the MLCC paper's Table 1 geometry with pinned-pinned modes (hub angle = chord angle + root slope), a plate
# thickness, a hub encoder per joint and two strain gauges per link. Not a paper's arm.
name: gauged_table1_pinned
source: "MLCC paper Table 1 (lengths, densities, EI, motors); the rest are test assumptions"
gravity: [0.0, 0.0]
links:
  - length: 1.0
    linear_density: 4.68
    flexural_rigidity: 1025.0
    n_modes: 2
    mode_shape: pinned_pinned
    thickness: {value: 0.01, unit: m, source: "assumption (test arm)"}
  - length: 1.0
    linear_density: 4.68
    flexural_rigidity: 1025.0
    n_modes: 2
    mode_shape: pinned_pinned
    thickness: {value: 0.01, unit: m, source: "assumption (test arm)"}
joints:
  - {stall_torque: 66.0, no_load_speed: 3.5}
  - {stall_torque: 29.0, no_load_speed: 3.5}
payload: {mass: 0.0, inertia: 0.0}
sensors:
  encoders:
    - {joint: 1, resolution: {value: 1.534e-5, unit: rad, source: "assumption: 4096-count encoder behind a 100:1 gear"}}
    - {joint: 2, resolution: 1.534e-5}
  strain_gauges:
    - {link: 1, position: 0.25, gain: 1.0, bias: 0.0}
    - {link: 1, position: 0.60, gain: 2.0, bias: 1.0e-5}
    - {link: 2, position: 0.25}
    - {link: 2, position: 0.60, gain: 0.5, bias: -2.0e-5}
