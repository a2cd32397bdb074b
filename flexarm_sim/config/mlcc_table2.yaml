# MLCC paper (Korayem et al., Scientia Iranica 2010), Table 2
# Every value: {value, unit, source}. 'assumption' marks what the paper does not give.
name: mlcc_table2
source: "MLCC paper (Korayem et al., Scientia Iranica 2010), Table 2"
notes: >-
  The softer arm of the MLCC paper. Same assumptions as mlcc_table1.
gravity: {value: [0.0, 0.0], unit: m/s^2, source: "assumption: motion in the horizontal plane (no gravity), as in Yao 1993 and Robotica 2009; the MLCC paper does not say"}
links:
  - length: {value: 1.0, unit: m, source: "MLCC paper (Korayem et al., Scientia Iranica 2010) Table 2"}
    linear_density: {value: 4.68, unit: kg/m, source: "MLCC paper (Korayem et al., Scientia Iranica 2010) Table 2"}
    flexural_rigidity: {value: 100.0, unit: N m^2, source: "MLCC paper (Korayem et al., Scientia Iranica 2010) Table 2"}
    n_modes: {value: 2, unit: "1", source: "MLCC paper: plant with two elastic modes per link"}
    mode_shape: {value: pinned_pinned, source: "simply supported sin(j pi x / L), as in the seeds"}
    modal_damping: {value: 0.0, unit: "1", source: "assumption: undamped, none given"}
  - length: {value: 1.0, unit: m, source: "MLCC paper (Korayem et al., Scientia Iranica 2010) Table 2"}
    linear_density: {value: 4.68, unit: kg/m, source: "MLCC paper (Korayem et al., Scientia Iranica 2010) Table 2"}
    flexural_rigidity: {value: 100.0, unit: N m^2, source: "MLCC paper (Korayem et al., Scientia Iranica 2010) Table 2"}
    n_modes: {value: 2, unit: "1", source: "MLCC paper: plant with two elastic modes per link"}
    mode_shape: {value: pinned_pinned, source: "simply supported sin(j pi x / L), as in the seeds"}
    modal_damping: {value: 0.0, unit: "1", source: "assumption: undamped, none given"}
joints:
  - stall_torque: {value: 46.0, unit: N m, source: "MLCC paper (Korayem et al., Scientia Iranica 2010) Table 2 (T_s1, omega_n1)"}
    no_load_speed: {value: 3.5, unit: rad/s, source: "MLCC paper (Korayem et al., Scientia Iranica 2010) Table 2 (T_s1, omega_n1)"}
    mass: {value: 0.0, unit: kg, source: "assumption: not given"}
    hub_inertia: {value: 0.0, unit: kg m^2, source: "assumption: not given"}
    viscous_friction: {value: 0.0, unit: N m s/rad, source: "assumption: not given"}
  - stall_torque: {value: 19.0, unit: N m, source: "MLCC paper (Korayem et al., Scientia Iranica 2010) Table 2 (T_s2, omega_n2)"}
    no_load_speed: {value: 3.5, unit: rad/s, source: "MLCC paper (Korayem et al., Scientia Iranica 2010) Table 2 (T_s2, omega_n2)"}
    mass: {value: 0.0, unit: kg, source: "assumption: not given"}
    hub_inertia: {value: 0.0, unit: kg m^2, source: "assumption: not given"}
    viscous_friction: {value: 0.0, unit: N m s/rad, source: "assumption: not given"}
payload:
  mass: {value: 0.0, unit: kg, source: "set per trial by the payload search"}
  inertia: {value: 0.0, unit: kg m^2, source: "assumption: point-mass payload"}
