# Yao, Korayem, Basu 1993, Appendix 2
# Every value: {value, unit, source}. 'assumption' marks what the paper does not give.
name: yao1993
source: "Yao, Korayem, Basu 1993, Appendix 2"
notes: >-
  EI = E I = 1.06e11 N/m^2 x 9.9e-12 m^4 = 1.0494 N m^2. One simply supported mode per link (Yao 1993, Simulation conditions). Both joints use the one stall torque 0.63 N m and no-load speed 3.5 rad/s given (k1 = 0.63, k2 = 0.18 = 0.63/3.5). The end-effector mass m_e = 0.1 kg is the search's initial load, not part of the arm.
gravity: {value: [0.0, 0.0], unit: m/s^2, source: "assumption: motion in the horizontal plane (no gravity), as in Yao 1993 and Robotica 2009; the MLCC paper does not say"}
links:
  - length: {value: 1.05, unit: m, source: "Yao, Korayem, Basu 1993, Appendix 2"}
    linear_density: {value: 0.405, unit: kg/m, source: "Yao, Korayem, Basu 1993, Appendix 2"}
    flexural_rigidity: {value: 1.0494, unit: N m^2, source: "Yao, Korayem, Basu 1993, Appendix 2: E = 1.06e11 N/m^2, I = 9.9e-12 m^4"}
    n_modes: {value: 1, unit: "1", source: "Yao, Korayem, Basu 1993, Appendix 2: one simply supported mode per link"}
    mode_shape: {value: pinned_pinned, source: "simply supported sin(j pi x / L), as in the seeds"}
    modal_damping: {value: 0.0, unit: "1", source: "assumption: undamped, none given"}
  - length: {value: 1.05, unit: m, source: "Yao, Korayem, Basu 1993, Appendix 2"}
    linear_density: {value: 0.405, unit: kg/m, source: "Yao, Korayem, Basu 1993, Appendix 2"}
    flexural_rigidity: {value: 1.0494, unit: N m^2, source: "Yao, Korayem, Basu 1993, Appendix 2: E = 1.06e11 N/m^2, I = 9.9e-12 m^4"}
    n_modes: {value: 1, unit: "1", source: "Yao, Korayem, Basu 1993, Appendix 2: one simply supported mode per link"}
    mode_shape: {value: pinned_pinned, source: "simply supported sin(j pi x / L), as in the seeds"}
    modal_damping: {value: 0.0, unit: "1", source: "assumption: undamped, none given"}
joints:
  - stall_torque: {value: 0.63, unit: N m, source: "Yao, Korayem, Basu 1993, Appendix 2"}
    no_load_speed: {value: 3.5, unit: rad/s, source: "Yao, Korayem, Basu 1993, Appendix 2"}
    mass: {value: 0.0, unit: kg, source: "assumption: not given"}
    hub_inertia: {value: 0.0, unit: kg m^2, source: "assumption: not given"}
    viscous_friction: {value: 0.0, unit: N m s/rad, source: "assumption: not given"}
  - stall_torque: {value: 0.63, unit: N m, source: "Yao, Korayem, Basu 1993, Appendix 2"}
    no_load_speed: {value: 3.5, unit: rad/s, source: "Yao, Korayem, Basu 1993, Appendix 2"}
    mass: {value: 0.0, unit: kg, source: "assumption: not given"}
    hub_inertia: {value: 0.0, unit: kg m^2, source: "assumption: not given"}
    viscous_friction: {value: 0.0, unit: N m s/rad, source: "assumption: not given"}
payload:
  mass: {value: 0.0, unit: kg, source: "set per trial by the payload search"}
  inertia: {value: 0.0, unit: kg m^2, source: "assumption: point-mass payload"}
