# The demo's parameters: one file for all three nodes (ros2 run ... --ros-args --params-file),
# also read by the in-process flexarm-mlcc (sections plant / controller / search).
plant:
  ros__parameters:
    arm: mlcc_table1          # MLCC paper Table 1 arm, two modes per link
    mode: lockstep
    control_period: 0.001
    substeps: 4
controller:
  ros__parameters:
    arm: mlcc_table1          # nominal model: same arm ...
    modes_per_link: 1         # ... with one mode per link (MLCC paper)
    control_mode: smc
    run_duration: 3.0         # 2 s motion + 1 s hold
    lam: 10.0
    K: 25.0
    phi: 0.1
    trajectory:
      type: quintic
      q0: [0.0, 0.0]
      qf: [1.0, 0.5]
      duration: 2.0
search:
  ros__parameters:
    output_dir: out/demo
    accuracy_bound: 0.01      # R_p = 10 mm (the bound of Yao 1993)
    payload_min: 0.0
    payload_max: 10.0
    coarse_points: 6
    tolerance: 0.01
    controller_follows_payload: true
    open_loop: true
