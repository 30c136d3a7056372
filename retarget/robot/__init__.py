"""The robot model: the G1's constants, its generated MJCF and URDF, segment frames and kinematics, and
clips made from its own poses (:mod:`.poses`: the default stance held).

May import :mod:`robostriker.mocap` and the modules at the top of :mod:`robostriker.retarget`; never the
IK, the library, the formats or the report.
"""
