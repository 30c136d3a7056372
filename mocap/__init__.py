"""Human motion in: readers for BVH and Xsens MVNX, skeleton families, normalisation and clip operations."""

from robostriker.mocap.errors import InputError
from robostriker.mocap.motion import Motion, MotionMeta, Skeleton, forward_kinematics

__all__ = ["InputError", "Motion", "MotionMeta", "Skeleton", "forward_kinematics"]
