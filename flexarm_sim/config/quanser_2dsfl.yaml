# Quanser 2-DOF Serial Flexible Link (2DSFL), documented parameters
# Sources: ../shared/realarm/quanser_2dsfl/config_2dslf.m and config_2dslf_sensors.m (the expressions, not
# their stale comments), README.md there. 'assumption' marks what those files do not give.
name: quanser_2dsfl
source: "Quanser 2DSFL, config_2dslf.m / config_2dslf_sensors.m (basta/quanser-2-dof-serial-flexible-link, MIT)"
notes: >-
  Horizontal plane. Two spring-steel plates clamped to harmonic-drive output shafts; the elbow drive and its
  motor are a rigid body at link 1's tip; link 2 carries a small end block. Current-driven motors; hub
  encoders after the gearbox; one strain gauge at each plate's base. The rig's controller (filters, bias
  removal, LQR) is not part of the arm: flexarm_control.state_feedback.
gravity: {value: [0.0, 0.0], unit: m/s^2, source: "README: planar, horizontal (gravity out of plane)"}
links:
  - length: {value: 0.202, unit: m, source: "config_2dslf.m L1 (distance from tip load to base strain gauge)"}
    linear_density: {value: 0.7596759, unit: kg/m, source: "assumption: steel 7850 kg/m^3 (README: density not given) x X1 x T1 = 7850 x 0.0762 x 0.00127"}
    flexural_rigidity: {value: 2.690451, unit: N m^2, source: "config_2dslf.m Me*X1*T1^3/12 (Me = 2.068427e11 Pa, X1 = 3.0 in, T1 = 0.050 in); = Ks1_th*L1/3"}
    thickness: {value: 0.00127, unit: m, source: "config_2dslf.m T1 = 0.050 in"}
    n_modes: {value: 2, unit: "1", source: "assumption: two clamped-loaded modes per link (issue 11: converge in one or two)"}
    mode_shape: {value: clamped_loaded, source: "plate clamped to the drive's output shaft, carrying the elbow assembly (README)"}
    modal_damping: {value: 0.0, unit: "1", source: "config_2dslf.m B12 = 0 (neglected)"}
    tip_body:
      mass: {value: 1.578, unit: kg, source: "config_2dslf.m M12 (link 1 end-effector: elbow drive and motor)"}
      inertia: {value: 0.170434272, unit: kg m^2, source: "config_2dslf.m J12 = J12_cad - M12*0.079^2 (CAD, wrt Z1); assumption: read as the rotary inertia about the body's centre of mass, the centre on the link-1 tip axis (offset 0)"}
      offset: {value: 0.0, unit: m, source: "assumption: centre of mass on the link-1 tip axis (README: J about the link-1 tip axis)"}
  - length: {value: 0.20185, unit: m, source: "config_2dslf.m L2 (distance from tip load to base strain gauge)"}
    linear_density: {value: 0.265886565, unit: kg/m, source: "assumption: steel 7850 kg/m^3 x X2 x T2 = 7850 x 0.0381 x 0.000889"}
    flexural_rigidity: {value: 0.4614123, unit: N m^2, source: "config_2dslf.m Me*X2*T2^3/12 (X2 = 1.5 in, T2 = 0.035 in); = Ks2_th*L2/3"}
    thickness: {value: 0.000889, unit: m, source: "config_2dslf.m T2 = 0.035 in"}
    n_modes: {value: 2, unit: "1", source: "assumption: two clamped-loaded modes per link"}
    mode_shape: {value: clamped_loaded, source: "plate clamped to the elbow drive's output shaft, carrying the end block"}
    modal_damping: {value: 0.2037, unit: "1", source: "config_2dslf.m B22 = 0.085608 N m s/rad (torque impulse test) as the damper of the lumped torsional model: zeta = B22/(2 sqrt(Ks2_th J22)), Ks2_th = 6.858 N m/rad, J22 = J22_meas = 0.0064387 kg m^2"}
    tip_body:
      mass: {value: 0.157, unit: kg, source: "config_2dslf.m M22 (link 2 end-effector block)"}
      inertia: {value: 3.2472964e-5, unit: kg m^2, source: "config_2dslf.m J22_meas - M22*L22^2 = M22*(a22^2 + b22^2)/12 (a22 = 44.5 mm, b22 = 22.4 mm): the block about its centre"}
      offset: {value: 0.0, unit: m, source: "assumption: the block's centre on the link-2 tip (J22_meas puts it at L22 = 0.202 m ~ L2)"}
joints:
  - mass: {value: 0.0, unit: kg, source: "the shoulder drive is fixed to the base"}
    hub_inertia: {value: 0.00073616, unit: kg m^2, source: "config_2dslf.m J1fix (the drive's output side; its J11 = Kg1^2*Jm1 + J1fix adds the rotor, here the motor's rotor_inertia)"}
    viscous_friction: {value: 4.0, unit: N m s/rad, source: "config_2dslf.m B11 (adjusted from open-loop step response, at the drive #1 output)"}
    coulomb_friction: {value: 0.0, unit: N m, source: "assumption: none documented"}
    coulomb_velocity: {value: 0.01, unit: rad/s, source: "assumption: regularisation speed of the (zero) Coulomb term"}
    motor:
      type: current
      gear_ratio: {value: 100.0, unit: "1", source: "config_2dslf.m Kg1"}
      torque_constant: {value: 0.119, unit: N m/A, source: "config_2dslf.m Kt1 = Km1"}
      back_emf_constant: {value: 0.119, unit: V s/rad, source: "config_2dslf.m Km1"}
      efficiency: {value: 0.75, unit: "1", source: "config_2dslf.m Ktg1 = 0.75*Kt1*Kg1"}
      current_limit: {value: 0.94, unit: A, source: "README: the supplied controller limits the shoulder current to +-0.94 A"}
      voltage_limit: {value: 28.0, unit: V, source: "config_2dslf.m V_MAX (AMPAQ maximum output voltage)"}
      resistance: {value: 2.5, unit: ohm, source: "assumption: not given in config_2dslf.m; a typical armature resistance for a 0.119 N m/A motor"}
      rotor_inertia: {value: 6.28e-6, unit: kg m^2, source: "config_2dslf.m Jm1 (at the motor #1 shaft)"}
      command: current
  - mass: {value: 0.0, unit: kg, source: "the elbow drive's mass is link 1's tip body"}
    hub_inertia: {value: 0.00044455, unit: kg m^2, source: "config_2dslf.m J2fix (the drive's output side; its J21 = Kg2^2*Jm2 + J2fix adds the rotor, here the motor's rotor_inertia: it turns relative to link 1's tip, not with link 2)"}
    viscous_friction: {value: 1.5, unit: N m s/rad, source: "config_2dslf.m B21 (adjusted from open-loop step response, at the drive #2 output)"}
    coulomb_friction: {value: 0.0, unit: N m, source: "assumption: none documented"}
    coulomb_velocity: {value: 0.01, unit: rad/s, source: "assumption: regularisation speed of the (zero) Coulomb term"}
    motor:
      type: current
      gear_ratio: {value: 50.0, unit: "1", source: "config_2dslf.m Kg2"}
      torque_constant: {value: 0.0232, unit: N m/A, source: "config_2dslf.m Kt2 = Km2"}
      back_emf_constant: {value: 0.0232, unit: V s/rad, source: "config_2dslf.m Km2"}
      efficiency: {value: 0.75, unit: "1", source: "config_2dslf.m Ktg2 = 0.75*Kt2*Kg2"}
      current_limit: {value: 1.2, unit: A, source: "README: the supplied controller limits the elbow current to +-1.2 A"}
      voltage_limit: {value: 28.0, unit: V, source: "config_2dslf.m V_MAX"}
      resistance: {value: 5.0, unit: ohm, source: "assumption: not given in config_2dslf.m; a typical armature resistance for a 0.0232 N m/A motor"}
      rotor_inertia: {value: 1.03e-6, unit: kg m^2, source: "config_2dslf.m Jm2 (at the motor #2 shaft)"}
      command: current
payload:
  mass: {value: 0.0, unit: kg, source: "the recordings carry no payload beyond the end block (link 2's tip body)"}
  inertia: {value: 0.0, unit: kg m^2, source: "as mass"}
sensors:
  encoders:
    - {joint: 1, resolution: 1.5339808e-5}   # config_2dslf_sensors.m KE_D1 = 2 pi/(4*1024)/Kg1 (rad/count)
    - {joint: 2, resolution: 3.0679616e-5}   # config_2dslf_sensors.m KE_D2 = 2 pi/(4*1024)/Kg2 (its comment 1.9175e-5 is stale)
  strain_gauges:
    - {link: 1, position: 0.0, gain: -1.0, bias: 0.0}  # README: one gauge at the base of each plate (L1 is measured from it)
    - {link: 2, position: 0.0, gain: -1.0, bias: 0.0}  # the amplifier applies K*_strain_b: the reading is strain
  # gain -1: the sign of the rig's gauge reading. The recordings' deflection signals are negative while a hub
  # accelerates positive (the tip lags: w(L) < 0), so the rig's K_defl*reading is +w(L)/L; the model's surface
  # strain -(T/2) w''(0) gives -w(L)/L for a tip-loaded cantilever.
