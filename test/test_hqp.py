"""The strict hierarchy (core/control/hqp.py) on small problems with known lexicographic optima."""

from __future__ import annotations

import numpy as np
import pytest

from rebar_planner.core.control.hqp import SOLVED, HierarchicalQp, Hierarchy, NullSpace


def _three_unknowns(bound: float, target_x0: float = 1.0, equality: float = 1.0) -> Hierarchy:
    """x in R^3: level 1 ``x0 + x1 + x2 = equality`` and ``-bound <= x <= bound``; level 2 ``x0 = target_x0``;
    level 3 ``0.5 |x|^2 - x1`` (it wants x1 at 1)."""
    return Hierarchy(equality_matrix=np.ones((1, 3)), equality_target=np.array([equality]),
                     slack_rows=np.array([False]), inequality_matrix=np.eye(3), lower=np.full(3, -bound),
                     upper=np.full(3, bound), tasks=[(np.array([[1.0, 0.0, 0.0]]), np.array([target_x0]))],
                     last_hessian_diagonal=np.ones(3), last_gradient=np.array([0.0, -1.0, 0.0]))


def test_closed_form_when_no_inequality_binds():
    solution = HierarchicalQp().solve(_three_unknowns(bound=10.0))
    assert solution.status == SOLVED and solution.qp_levels == ()
    # Level 2 takes x0 = 1 whatever level 3 wants; level 3 splits the rest: min 0.5 (x1^2 + x2^2) - x1, x1 + x2 = 0.
    np.testing.assert_allclose(solution.x, [1.0, 0.5, -0.5], atol=1e-12)


def test_bounds_bind_at_both_levels_and_level_2_stays_optimal():
    solution = HierarchicalQp().solve(_three_unknowns(bound=0.6))
    assert solution.status == SOLVED and solution.qp_levels == (2, 3)
    # Level 2 gets as close to x0 = 1 as the bound lets it (0.6), and level 3 cannot take it back: on
    # x1 + x2 = 0.4 it would put x1 at 0.7, the bound holds it at 0.6.
    np.testing.assert_allclose(solution.x, [0.6, 0.6, -0.2], atol=1e-5)
    np.testing.assert_allclose(solution.slack, 0.0)


def test_a_level_1_row_that_cannot_hold_takes_its_least_violation_first():
    h = _three_unknowns(bound=0.6, equality=2.5)  # x0 + x1 + x2 <= 1.8 within the bounds
    h.slack_rows[:] = True
    solution = HierarchicalQp().solve(h)
    assert solution.status == SOLVED and solution.qp_levels[0] == 1
    np.testing.assert_allclose(solution.slack, [-0.7], atol=1e-5)  # frozen, then levels 2 and 3 have nothing left
    np.testing.assert_allclose(solution.x, [0.6, 0.6, 0.6], atol=1e-5)


def test_a_level_with_an_empty_null_space_is_skipped():
    h = _three_unknowns(bound=10.0)
    h.tasks = [(np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -1.0]]), np.array([1.0, 0.2]))]  # with level 1: all of x
    solution = HierarchicalQp().solve(h)
    assert solution.status == SOLVED and solution.qp_levels == ()
    np.testing.assert_allclose(solution.x, [1.0, 0.1, -0.1], atol=1e-12)


@pytest.mark.parametrize("rank", [5, 3])
def test_null_space_basis_and_least_norm_solution(rank):
    rng = np.random.default_rng(rank)
    matrix = rng.standard_normal((5, rank)) @ rng.standard_normal((rank, 8))  # rank 3: the SVD path
    target = rng.standard_normal(5)
    factor = NullSpace(matrix, 1e-9)
    assert factor.basis.shape == (8, 8 - rank)
    np.testing.assert_allclose(matrix @ factor.basis, 0.0, atol=1e-10)
    np.testing.assert_allclose(factor.basis.T @ factor.basis, np.eye(8 - rank), atol=1e-10)
    np.testing.assert_allclose(factor.solve(target), np.linalg.pinv(matrix) @ target, atol=1e-9)


def test_a_middle_level_that_conflicts_with_level_1_keeps_its_least_residual():
    h = _three_unknowns(bound=10.0)
    # Level 2 also asks x0 + x1 + x2 = 2, which level 1 fixes at 1: the stacked rows are dependent, the levels
    # are solved one by one, and level 2's other row (x0 = 1) is still met.
    h.tasks = [(np.array([[1.0, 1.0, 1.0], [1.0, 0.0, 0.0]]), np.array([2.0, 1.0]))]
    solution = HierarchicalQp().solve(h)
    assert solution.status == SOLVED and solution.qp_levels == ()
    np.testing.assert_allclose(solution.x, [1.0, 0.5, -0.5], atol=1e-9)
