"""Whole-body trajectory optimization of one mode transition (paper section IV-C, eq. 9-10).

``TransitionSolver(robot).solve(grid, source, destination, initial_state)`` returns a
``TransitionResult``; ``check.check_transition`` re-checks one with pinocchio and coal.
"""
