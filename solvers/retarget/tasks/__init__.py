"""The IK tasks of the retargeter, one module each.

Each class owns its placo task(s) and constants: ``configure`` sets priorities and weights, and
``set_target`` (where the task follows the clip) sets the frame's target. The retargeter
(solvers.retarget.retargeter) builds them in a fixed order and ties them together frame by frame.

- feet: both soles HARD where they stand;
- com: the three per-axis COM tasks and the COM modes;
- seat: the seat contact, HARD until seat-off, then released and one-sided;
- pelvis: the soft pull toward the sitting tilt;
- markers: one SOFT position task per marker, weighted from the IK settings;
- regularization: joint motion, heavier on the light distal joints.
"""
