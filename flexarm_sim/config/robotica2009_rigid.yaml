# Korayem, Nikoobin, Azimirad, Robotica 2009, Table I
# Every value: {value, unit, source}. 'assumption' marks what the paper does not give.
name: robotica2009_rigid
source: "Korayem, Nikoobin, Azimirad, Robotica 2009, Table I"
notes: >-
  The rigid case (Table III, Table V 'rigid'): zero modes per link; EI is unused. Link mass 3 kg over 0.5 m gives 6 kg/m. The extraction garbles E of Table I ('E = x10^-10'); with I = 2.5e-9 m^4 the EI values of Table V (50 and 5 N m^2) mean E = 2e10 and 2e9 N/m^2: EI is taken from Table V.
gravity: {value: [0.0, 0.0], unit: m/s^2, source: "assumption: motion in the horizontal plane (no gravity), as in Yao 1993 and Robotica 2009; the MLCC paper does not say"}
links:
  - length: {value: 0.5, unit: m, source: "Korayem, Nikoobin, Azimirad, Robotica 2009, Table I (m = 3 kg, L = 0.5 m)"}
    linear_density: {value: 6.0, unit: kg/m, source: "Korayem, Nikoobin, Azimirad, Robotica 2009, Table I (m = 3 kg, L = 0.5 m)"}
    flexural_rigidity: {value: 50.0, unit: N m^2, source: "Robotica 2009 Table V"}
    n_modes: {value: 0, unit: "1", source: "Robotica 2009: two modes per link; zero for the rigid case"}
    mode_shape: {value: pinned_pinned, source: "simply supported sin(j pi x / L), as in the seeds"}
    modal_damping: {value: 0.0, unit: "1", source: "assumption: undamped, none given"}
  - length: {value: 0.5, unit: m, source: "Korayem, Nikoobin, Azimirad, Robotica 2009, Table I (m = 3 kg, L = 0.5 m)"}
    linear_density: {value: 6.0, unit: kg/m, source: "Korayem, Nikoobin, Azimirad, Robotica 2009, Table I (m = 3 kg, L = 0.5 m)"}
    flexural_rigidity: {value: 50.0, unit: N m^2, source: "Robotica 2009 Table V"}
    n_modes: {value: 0, unit: "1", source: "Robotica 2009: two modes per link; zero for the rigid case"}
    mode_shape: {value: pinned_pinned, source: "simply supported sin(j pi x / L), as in the seeds"}
    modal_damping: {value: 0.0, unit: "1", source: "assumption: undamped, none given"}
joints:
  - stall_torque: {value: 8.0, unit: N m, source: "Korayem, Nikoobin, Azimirad, Robotica 2009, Table I"}
    no_load_speed: {value: 3.5, unit: rad/s, source: "Korayem, Nikoobin, Azimirad, Robotica 2009, Table I"}
    mass: {value: 0.0, unit: kg, source: "assumption: not given"}
    hub_inertia: {value: 0.0, unit: kg m^2, source: "assumption: not given"}
    viscous_friction: {value: 0.0, unit: N m s/rad, source: "assumption: not given"}
  - stall_torque: {value: 8.0, unit: N m, source: "Korayem, Nikoobin, Azimirad, Robotica 2009, Table I"}
    no_load_speed: {value: 3.5, unit: rad/s, source: "Korayem, Nikoobin, Azimirad, Robotica 2009, Table I"}
    mass: {value: 0.0, unit: kg, source: "assumption: not given"}
    hub_inertia: {value: 0.0, unit: kg m^2, source: "assumption: not given"}
    viscous_friction: {value: 0.0, unit: N m s/rad, source: "assumption: not given"}
payload:
  mass: {value: 0.0, unit: kg, source: "set per trial by the payload search"}
  inertia: {value: 0.0, unit: kg m^2, source: "assumption: point-mass payload"}
