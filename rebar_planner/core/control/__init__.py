"""Tracking control (paper section VI-D): state estimation, reference, centroidal MPC, QP whole-body control.

``LocomotionController`` ties them together; ``loop.run_lockstep`` closes the loop with the
MuJoCo simulator in one process.
"""
