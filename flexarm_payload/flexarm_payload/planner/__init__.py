"""Optimal rest-to-rest trajectories and maximum payload by the indirect method (Robotica 2009).

Pure library (no rclpy); the plant is :class:`flexarm_sim.model.FlexibleArm`. Modules:
``canonical`` (the compiled canonical system), ``problem`` (the TPBVP and its control law),
``solve`` (one payload), ``verify`` (eq. 17 on the plant), ``max_payload`` (the Fig. 2 search
and a direct-collocation reference), ``boundary`` (elbow branches), ``waypoints`` (output for
the controller), ``vibration`` (Section 5.5) and ``cli`` (``flexarm-plan``).
"""
