"""Human motion onto the G1: the robot model, the IK, the motion library, its file formats and report.

The layers, each importing only those above it in this list:

- this folder's own modules: :mod:`.clip` (the robot clip and its ``.npz`` file, :mod:`.npz`), the
  retargeting configuration (:mod:`.config`), provenance, post-processing of a trajectory (:mod:`.post`)
  and the quality and smoothness measures (:mod:`.metrics`, :mod:`.smoothness`);
- :mod:`.robot`: the G1's constants, MJCF and URDF models, frames, forward kinematics and pose clips;
- :mod:`.ik`: targets, limits, contacts, balance and the two solvers, and the command that runs them;
- :mod:`.formats` (other tools' files, in and out) and :mod:`.library` (the versioned library and its
  validation), side by side: neither imports the other;
- :mod:`.report`: the library's static website, plots and videos.

Nothing here imports :mod:`robostriker.skills`, :mod:`robostriker.strategy` or :mod:`robostriker.cli`;
``tests/test_layout.py`` reads every import and fails on an edge against this order.
"""
