# The MLCC paper arms' sensitivity grid (make reproduce): accuracy bound R_p x motion time T,
# joint quintic (0, 0) -> (1, 0.5) rad in T, then 1 s of hold; plant 2 modes/link, nominal model 1.
name: mlcc_rp_T_grid
base:
  controller:
    modes_per_link: 1
    control_mode: smc
    trajectory: {type: quintic, q0: [0.0, 0.0], qf: [1.0, 0.5]}
  search: {payload_min: 0.0, payload_max: 40.0, coarse_points: 6, tolerance: 0.01, open_loop: true}
axes:
  - name: arm
    parameters:
      plant.arm: [mlcc_table1, mlcc_table2]
      controller.arm: [mlcc_table1, mlcc_table2]
  - parameter: search.accuracy_bound
    values: [0.005, 0.01, 0.02, 0.04]
  - name: motion_time
    parameters:
      controller.trajectory.duration: [2.0, 3.0, 4.0]
      controller.run_duration: [3.0, 4.0, 5.0]
