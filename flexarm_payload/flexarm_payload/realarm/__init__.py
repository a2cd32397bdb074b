"""The Quanser 2DSFL rig (``../shared/realarm/quanser_2dsfl/``): its recordings, bags, signal
chain check, ring-down analysis and the validation of the plant model against it.

Modules: :mod:`.export` (the rig's export folders -> :class:`~.export.Recording`),
:mod:`.convert` (recording <-> rosbag2 MCAP bag, ``flexarm-rig-to-bag``), :mod:`.rig` (the
rig's controller for an arm; the logged commands recomputed), :mod:`.ringdown` (damped
sinusoid fits), :mod:`.validate` (the rig's closed loop around the plant,
``flexarm-validate``), :mod:`.identify` (least-squares identification of an arm file's
uncertain parameters; :mod:`.identified_arm` writes the identified arm file, :mod:`.identify_report`
its figures and tables, :mod:`.identify_cli` is ``flexarm-identify``). Plain modules: only the bag writer/reader use rclpy's serialisation.
"""
