# Quanser 2-DOF Serial Flexible Link (2DSFL), documented parameters
# Sources: ../shared/realarm/quanser_2dsfl/config_2dslf.m and config_2dslf_sensors.m (the expressions, not
# their stale comments), README.md there. 'assumption' marks what those files do not give.
# identified by flexarm-identify from factory (fsf) on 2026-12-22 (values marked in 'source')
name: quanser_2dsfl_identified
source: Quanser 2DSFL, config_2dslf.m / config_2dslf_sensors.m (basta/quanser-2-dof-serial-flexible-link, MIT)
notes: 'Horizontal plane. Two spring-steel plates clamped to harmonic-drive output shafts; the elbow drive and its motor are a rigid body at link 1''s tip; link 2 carries a small end block. Current-driven motors; hub encoders after the gearbox; one strain gauge at each plate''s base. The rig''s controller (filters, bias removal, LQR) is not part of the arm: flexarm_control.state_feedback.'
gravity: {value: [0.0, 0.0], unit: m/s^2, source: 'README: planar, horizontal (gravity out of plane)'}
links:
- length: {value: 0.202, unit: m, source: config_2dslf.m L1 (distance from tip load to base strain gauge)}
  linear_density: {value: 0.7628641277315319, unit: kg/m, source: identified by flexarm-identify from factory (fsf) on 2026-12-22, note: 'documented: 0.7596759 (assumption: steel 7850 kg/m^3 (README: density not given) x X1 x T1 = 7850 x 0.0762 x 0.00127); density factor 1.0042 +- 1.31e-05'}
  flexural_rigidity: {value: 2.7847685473912147, unit: N m^2, source: identified by flexarm-identify from factory (fsf) on 2026-12-22, note: 'documented: 2.690451 (config_2dslf.m Me*X1*T1^3/12 (Me = 2.068427e11 Pa, X1 = 3.0 in, T1 = 0.050 in); = Ks1_th*L1/3); ei_factor1 factor 1.03506 +- 1.04e-05'}
  thickness: {value: 0.00127, unit: m, source: config_2dslf.m T1 = 0.050 in}
  n_modes: {value: 2, unit: '1', source: 'assumption: two clamped-loaded modes per link (issue 11: converge in one or two)'}
  mode_shape: {value: clamped_loaded, source: 'plate clamped to the drive''s output shaft, carrying the elbow assembly (README)'}
  modal_damping: {value: 0.0, unit: '1', source: config_2dslf.m B12 = 0 (neglected)}
  tip_body:
    mass: {value: 1.578, unit: kg, source: 'config_2dslf.m M12 (link 1 end-effector: elbow drive and motor)'}
    inertia: {value: 0.07026666327032564, unit: kg m^2, source: identified by flexarm-identify from factory (fsf) on 2026-12-22, note: 'documented: 0.170434272 (config_2dslf.m J12 = J12_cad - M12*0.079^2 (CAD, wrt Z1); assumption: read as the rotary inertia about the body''s centre of mass, the centre on the link-1 tip axis (offset 0)); tip_inertia1 value 0.0702667 +- 3.41e-05'}
    offset: {value: 0.0, unit: m, source: 'assumption: centre of mass on the link-1 tip axis (README: J about the link-1 tip axis)'}
- length: {value: 0.20185, unit: m, source: config_2dslf.m L2 (distance from tip load to base strain gauge)}
  linear_density: {value: 0.2670024447060362, unit: kg/m, source: identified by flexarm-identify from factory (fsf) on 2026-12-22, note: 'documented: 0.265886565 (assumption: steel 7850 kg/m^3 x X2 x T2 = 7850 x 0.0381 x 0.000889); density factor 1.0042 +- 1.31e-05'}
  flexural_rigidity: {value: 0.35980543342130133, unit: N m^2, source: identified by flexarm-identify from factory (fsf) on 2026-12-22, note: 'documented: 0.4614123 (config_2dslf.m Me*X2*T2^3/12 (X2 = 1.5 in, T2 = 0.035 in); = Ks2_th*L2/3); ei_factor2 factor 0.779792 +- 1.3e-05'}
  thickness: {value: 0.000889, unit: m, source: config_2dslf.m T2 = 0.035 in}
  n_modes: {value: 2, unit: '1', source: 'assumption: two clamped-loaded modes per link'}
  mode_shape: {value: clamped_loaded, source: 'plate clamped to the elbow drive''s output shaft, carrying the end block'}
  modal_damping: {value: 0.031623814036095446, unit: '1', source: identified by flexarm-identify from factory (fsf) on 2026-12-22, note: 'documented: 0.2037 (config_2dslf.m B22 = 0.085608 N m s/rad (torque impulse test) as the damper of the lumped torsional model: zeta = B22/(2 sqrt(Ks2_th J22)), Ks2_th = 6.858 N m/rad, J22 = J22_meas = 0.0064387 kg m^2); damping2 value 0.0316238 +- 1.72e-05'}
  tip_body:
    mass: {value: 0.157, unit: kg, source: config_2dslf.m M22 (link 2 end-effector block)}
    inertia: {value: 3.2472964e-05, unit: kg m^2, source: 'config_2dslf.m J22_meas - M22*L22^2 = M22*(a22^2 + b22^2)/12 (a22 = 44.5 mm, b22 = 22.4 mm): the block about its centre'}
    offset: {value: -2.1609906755761696e-08, unit: m, source: identified by flexarm-identify from factory (fsf) on 2026-12-22, note: 'documented: 0.0 (assumption: the block''s centre on the link-2 tip (J22_meas puts it at L22 = 0.202 m ~ L2)); tip_offset2 value -2.16099e-08 +- 6.12e-12'}
joints:
- mass: {value: 0.0, unit: kg, source: the shoulder drive is fixed to the base}
  hub_inertia: {value: 0.00073616, unit: kg m^2, source: 'config_2dslf.m J1fix (the drive''s output side; its J11 = Kg1^2*Jm1 + J1fix adds the rotor, here the motor''s rotor_inertia)'}
  viscous_friction: {value: 2.617354456432963, unit: N m s/rad, source: identified by flexarm-identify from factory (fsf) on 2026-12-22, note: 'documented: 4.0 (config_2dslf.m B11 (adjusted from open-loop step response, at the drive #1 output)); viscous1 value 2.61735 +- 2.78e-06'}
  coulomb_friction: {value: 0.55375204360208, unit: N m, source: identified by flexarm-identify from factory (fsf) on 2026-12-22, note: 'documented: 0.0 (assumption: none documented); coulomb1 value 0.553752 +- 8.02e-06'}
  coulomb_velocity: {value: 0.0032653621178341174, unit: rad/s, source: identified by flexarm-identify from factory (fsf) on 2026-12-22, note: 'documented: 0.01 (assumption: regularisation speed of the (zero) Coulomb term); coulomb_velocity1 factor 0.326536 +- 2.95e-05'}
  motor:
    type: current
    gear_ratio: {value: 100.0, unit: '1', source: config_2dslf.m Kg1}
    torque_constant: {value: 0.119, unit: N m/A, source: config_2dslf.m Kt1 = Km1}
    back_emf_constant: {value: 0.119, unit: V s/rad, source: config_2dslf.m Km1}
    efficiency: {value: 0.75, unit: '1', source: config_2dslf.m Ktg1 = 0.75*Kt1*Kg1}
    current_limit: {value: 0.94, unit: A, source: 'README: the supplied controller limits the shoulder current to +-0.94 A'}
    voltage_limit: {value: 28.0, unit: V, source: config_2dslf.m V_MAX (AMPAQ maximum output voltage)}
    resistance: {value: 2.5, unit: ohm, source: 'assumption: not given in config_2dslf.m; a typical armature resistance for a 0.119 N m/A motor'}
    rotor_inertia: {value: 6.28e-06, unit: kg m^2, source: 'config_2dslf.m Jm1 (at the motor #1 shaft)'}
    command: current
- mass: {value: 0.0, unit: kg, source: the elbow drive's mass is link 1's tip body}
  hub_inertia: {value: 0.00044455, unit: kg m^2, source: 'config_2dslf.m J2fix (the drive''s output side; its J21 = Kg2^2*Jm2 + J2fix adds the rotor, here the motor''s rotor_inertia: it turns relative to link 1''s tip, not with link 2)'}
  viscous_friction: {value: 0.29631417180927083, unit: N m s/rad, source: identified by flexarm-identify from factory (fsf) on 2026-12-22, note: 'documented: 1.5 (config_2dslf.m B21 (adjusted from open-loop step response, at the drive #2 output)); viscous2 value 0.296314 +- 4.51e-05'}
  coulomb_friction: {value: 0.25898267607223885, unit: N m, source: identified by flexarm-identify from factory (fsf) on 2026-12-22, note: 'documented: 0.0 (assumption: none documented); coulomb2 value 0.258983 +- 5.63e-05'}
  coulomb_velocity: {value: 0.0028288203993585494, unit: rad/s, source: identified by flexarm-identify from factory (fsf) on 2026-12-22, note: 'documented: 0.01 (assumption: regularisation speed of the (zero) Coulomb term); coulomb_velocity2 factor 0.282882 +- 3.28e-05'}
  motor:
    type: current
    gear_ratio: {value: 50.0, unit: '1', source: config_2dslf.m Kg2}
    torque_constant: {value: 0.0232, unit: N m/A, source: config_2dslf.m Kt2 = Km2}
    back_emf_constant: {value: 0.0232, unit: V s/rad, source: config_2dslf.m Km2}
    efficiency: {value: 0.75, unit: '1', source: config_2dslf.m Ktg2 = 0.75*Kt2*Kg2}
    current_limit: {value: 1.2, unit: A, source: 'README: the supplied controller limits the elbow current to +-1.2 A'}
    voltage_limit: {value: 28.0, unit: V, source: config_2dslf.m V_MAX}
    resistance: {value: 5.0, unit: ohm, source: 'assumption: not given in config_2dslf.m; a typical armature resistance for a 0.0232 N m/A motor'}
    rotor_inertia: {value: 1.03e-06, unit: kg m^2, source: 'config_2dslf.m Jm2 (at the motor #2 shaft)'}
    command: current
payload:
  mass: {value: 0.0, unit: kg, source: the recordings carry no payload beyond the end block (link 2's tip body)}
  inertia: {value: 0.0, unit: kg m^2, source: as mass}
sensors:
  encoders:
  - joint: 1
    resolution: 1.5339808e-05
  - joint: 2
    resolution: 3.0679616e-05
  strain_gauges:
  - link: 1
    position: 0.0
    gain: {value: -1.0278120395044765, source: identified by flexarm-identify from factory (fsf) on 2026-12-22, note: 'documented: -1.0; gauge_gain1 factor 1.02781 +- 1.18e-05'}
    bias: 0.0
  - link: 2
    position: 0.0
    gain: {value: -1.207756793201598, source: identified by flexarm-identify from factory (fsf) on 2026-12-22, note: 'documented: -1.0; gauge_gain2 factor 1.20776 +- 4.34e-06'}
    bias: 0.0
