"""Strict-priority hierarchical QP (Escande, Mansard and Wieber 2014; Bellicoso et al. 2016).

A hierarchy over one vector ``x`` under shared inequalities ``lower <= C x <= upper``:

1. level 1 is hard: ``E x = e``, but for its slack rows, whose least violation ``s`` (the smallest
   ``|s|`` with ``E x = e + s`` and the inequalities feasible) is found first and then frozen;
2. each middle level k minimises its residual ``|A_k x - b_k|^2`` over the optimal set of the levels
   above, which is ``x = x_k + N_k z`` (inside the inequalities): ``N_k`` a basis of the null space of
   every equality above, level 1's rows and each solved level's rows frozen at their optimum;
3. the last level minimises ``0.5 x^T diag(d) x + g^T x`` (``d > 0``: unique) over what is left.

Each level is first solved in closed form, without the inequalities: all at once when level 1's rows and
every middle level's rows are independent (each middle level is then met exactly: one KKT system of the
stacked rows under the last level's diagonal quadratic), else level by level, least squares on each null
space. If that ``x`` keeps every inequality it is the hierarchy's exact optimum (a feasible point that is
optimal without the inequalities is optimal with them, level by level) and no QP runs. Otherwise each
middle level is solved as a proxsuite QP in its null-space coordinates (no equality rows left), and the
last level too unless its closed form keeps the inequalities. Each QP starts on a working set of rows
(those the closed form breaks or nearly, with their groups) and adds the rows its optimum breaks until
it breaks none: the optimum over fewer rows that keeps all of them is the optimum over all. A level
whose null space is empty is skipped. When level 2's QP finds level 1 infeasible (the hard rows and the
inequalities cannot all hold), level 1's least slack is found by a QP and frozen, and the levels below
are solved again from that point.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import proxsuite
from scipy.linalg import lapack

SOLVED = "PROXQP_SOLVED"
_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
_NONE = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
_WARM = proxsuite.proxqp.InitialGuess.WARM_START


@dataclass
class Hierarchy:
    """One problem: level 1's equalities (some with a slack) and inequalities, middle tasks, a last quadratic."""

    equality_matrix: np.ndarray  # E (m, n)
    equality_target: np.ndarray  # e (m,)
    slack_rows: np.ndarray  # (m,) bool: rows of E that may be violated, by the least amount that keeps level 1 feasible
    inequality_matrix: np.ndarray  # C (p, n)
    lower: np.ndarray  # (p,), -inf where unbounded
    upper: np.ndarray  # (p,), inf where unbounded
    tasks: list[tuple[np.ndarray, np.ndarray]]  # (A_k, b_k) for levels 2, 3, ...: weights folded into the rows
    last_hessian_diagonal: np.ndarray  # d (n,) > 0
    last_gradient: np.ndarray  # g (n,)
    # (p,) rows with one id bind together (a foot's friction polygon): a QP's working set takes them together
    inequality_groups: np.ndarray | None = None


@dataclass
class HierarchySolution:
    """The optimum, proxsuite's status of the worst level, level 1's frozen slack and the levels that needed a QP."""

    x: np.ndarray
    status: str
    slack: np.ndarray  # (m,) E x - e settled for at level 1: zero but where the hard rows could not all hold
    qp_levels: tuple[int, ...] = field(default_factory=tuple)  # levels solved by a proxsuite QP ((): closed form)


class NullSpace:
    """A factorisation of ``A`` (rows <= cols or not): least-norm least-squares solutions of ``A x = b`` for any b,
    and ``basis``, an orthonormal basis of ``A``'s null space.

    A pivoted QR of ``A^T`` (LAPACK directly: numpy's wrappers cost more than these small factorisations) when
    ``A`` has full row rank; an SVD when a pivot falls below ``rank_tolerance`` times the largest.
    """

    def __init__(self, matrix: np.ndarray, rank_tolerance: float) -> None:
        rows, cols = matrix.shape
        self._svd = None
        if rows == 0:
            self._range, self._triangle, self._pivots = np.zeros((cols, 0)), np.zeros((0, 0)), np.zeros(0, int)
            self.basis = np.eye(cols)
            return
        if rows <= cols:
            qr, pivots, tau, _, _ = lapack.dgeqp3(matrix.T)  # A^T[:, pivots - 1] = Q R, |R_ii| non-increasing
            if abs(qr[rows - 1, rows - 1]) > rank_tolerance * abs(qr[0, 0]):
                full = np.zeros((cols, cols), order="F")
                full[:, :rows] = qr
                q, _, _ = lapack.dorgqr(full, tau)
                self._range, self._triangle, self._pivots = q[:, :rows], qr[:rows], pivots - 1
                self.basis = q[:, rows:]
                return
        u, s, vt, _ = lapack.dgesdd(matrix, full_matrices=1)
        rank = int(np.count_nonzero(s > rank_tolerance * s[0])) if s.size and s[0] > 0.0 else 0
        self._svd = (u[:, :rank].T, s[:rank], vt[:rank].T)
        self.basis = vt[rank:].T

    def solve(self, target: np.ndarray) -> np.ndarray:
        """The least-norm x minimising ``|A x - target|``."""
        if self._svd is not None:
            ut, s, v = self._svd
            return v @ ((ut @ target) / s)
        if self._pivots.size == 0:
            return np.zeros(self._range.shape[0])
        w, _ = lapack.dtrtrs(self._triangle, target[self._pivots], trans=1)  # R^T w = target in pivot order
        return self._range @ w


@dataclass
class _Level:
    """One middle level in the null space of those above: ``A_k N_{k-1}`` and its factorisation."""

    basis: np.ndarray  # N_{k-1} (n, r): the directions still free above this level
    matrix: np.ndarray  # A_k N_{k-1}
    factor: NullSpace  # of A_k N_{k-1}: N_k = N_{k-1} @ factor.basis


@dataclass
class _Inequalities:
    """The rows of ``lower <= C x <= upper`` with a finite bound (a row bounded by infinities on both sides binds
    nothing: a foot in the air)."""

    matrix: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    groups: np.ndarray
    rows: np.ndarray  # their indices among all the rows of C
    row_norms: np.ndarray

    @classmethod
    def of(cls, h: Hierarchy) -> _Inequalities:
        """Those of ``h``."""
        bounded = np.isfinite(h.lower) | np.isfinite(h.upper)
        groups = np.arange(h.lower.size) if h.inequality_groups is None else h.inequality_groups
        matrix = h.inequality_matrix[bounded]
        return cls(matrix, h.lower[bounded], h.upper[bounded], groups[bounded], np.flatnonzero(bounded),
                   np.sqrt(np.einsum("ij,ij->i", matrix, matrix)))

    def violation(self, x: np.ndarray) -> np.ndarray:
        """(rows,) how far ``x`` breaks each row (negative: how far inside it is)."""
        cx = self.matrix @ x
        return np.maximum(self.lower - cx, cx - self.upper)

    def grouped(self, rows: np.ndarray) -> np.ndarray:
        """(rows,) bool: ``rows`` and every row grouped with one of them."""
        hit = np.zeros(self.groups.max(initial=-1) + 1, dtype=bool)
        hit[self.groups[rows]] = True
        return hit[self.groups]


@dataclass
class _LevelQp:
    """One level in its null-space coordinates z: min 0.5 z^T H z + g^T z s.t. lower <= G z <= upper."""

    hessian: np.ndarray
    gradient: np.ndarray
    matrix: np.ndarray  # G
    lower: np.ndarray
    upper: np.ndarray
    keep_base: bool  # the bounds hold z = 0 (widened by the rounding of the levels above)


@dataclass(frozen=True)
class HqpSettings:
    """Tolerances of the hierarchy and of its proxsuite QPs."""

    eps_abs: float = 1e-6  # proxsuite's; also how far a closed-form x may break an inequality and still count
    # proxsuite's outer and inner iteration caps per QP: the level QPs of two case1 plans took at most 16 outer
    # iterations in 99.9 % of solves (26 at most) and 37 inner; an infeasible one runs to the caps (proxsuite's
    # 200 x 1500: 0.3 s; these: 25-50 ms), then level 1's least slack is found.
    max_iterations: int = 30
    max_inner_iterations: int = 50
    rank_tolerance: float = 1e-9  # a singular value (QR pivot) below this times the largest spans a null direction
    # proxsuite's primal infeasibility threshold: at its default (1e-4) it called 1-2 % of the feasible level QPs
    # of a case1 plan infeasible after a few iterations. A QP whose bounds hold z = 0 is never called infeasible.
    eps_primal_infeasibility: float = 1e-8
    # Ruiz equilibration: on these small, well-scaled QPs it took more time than it saved and failed more often.
    compute_preconditioner: bool = False
    # A QP's first working set: the rows the closed form breaks or comes this close to (in the rows' units: N, N m).
    working_set_margin: float = 1.0


class HierarchicalQp:
    """Solves a Hierarchy: closed form where no inequality binds, proxsuite QPs per level where one does."""

    def __init__(self, settings: HqpSettings | None = None) -> None:
        self.s = settings or HqpSettings()
        self._qps: dict[tuple[int, int, int], proxsuite.proxqp.dense.QP] = {}

    def solve(self, h: Hierarchy) -> HierarchySolution:
        """Level by level, each over the optimal set of the levels above."""
        no_slack = np.zeros(h.equality_target.size)
        # 1. Every level in closed form, no inequality: exact if it keeps them. First all at once (every middle
        # level met exactly), else level by level on the null spaces.
        x = self._stacked_closed_form(h)
        if x is not None and self._keeps(h, x):
            return HierarchySolution(x, SOLVED, no_slack)
        level1 = NullSpace(h.equality_matrix, self.s.rank_tolerance)
        x1 = level1.solve(h.equality_target)
        levels, last = self._null_spaces(h, level1.basis)
        if x is None:
            x_middle = self._middle_closed_form(h, x1, levels)
            x = x_middle + last @ self._last_closed_form(h, x_middle, last)
            if self._keeps(h, x):
                return HierarchySolution(x, SOLVED, no_slack)
        inequalities = _Inequalities.of(h)
        working = inequalities.grouped(inequalities.violation(x) > -self.s.working_set_margin)
        # 2. Level by level with the inequalities.
        x, status, methods = self._with_inequalities(h, inequalities, x1, levels, last, x, working, False)
        if status == SOLVED:
            return HierarchySolution(x, status, no_slack, methods)
        # 3. Level 1's hard rows and its inequalities cannot all hold (or proxsuite could not tell): its least
        # violation, frozen, and the levels below again from that point, which keeps every inequality.
        x, status = self.least_slack(h, inequalities)
        slack = h.equality_matrix @ x - h.equality_target
        if status != SOLVED:
            return HierarchySolution(x, status, slack, (1, *methods))
        x, status, methods = self._with_inequalities(h, inequalities, x, levels, last, x, working, True)
        return HierarchySolution(x, status, slack, (1, *methods))

    def _stacked_closed_form(self, h: Hierarchy) -> np.ndarray | None:
        """The last level's minimum over level 1's rows and every middle level's rows all met, from the KKT system
        ``S D^-1 S^T lambda = s + S D^-1 g``, ``x = D^-1 (S^T lambda - g)`` of the stacked rows S x = s: the
        hierarchy's optimum without inequalities when the rows are independent (each middle level is then met,
        its least residual). None when they are not (or too nearly: a row missed by more than eps_abs)."""
        rows = np.vstack([h.equality_matrix, *(matrix for matrix, _ in h.tasks)])
        targets = np.concatenate([h.equality_target, *(target for _, target in h.tasks)])
        if rows.shape[0] > rows.shape[1]:
            return None
        inverse = 1.0 / h.last_hessian_diagonal
        scaled = rows * inverse
        _, multipliers, info = lapack.dposv(scaled @ rows.T, targets + scaled @ h.last_gradient)
        if info != 0:
            return None
        x = inverse * (rows.T @ multipliers - h.last_gradient)
        return x if np.max(np.abs(rows @ x - targets)) <= self.s.eps_abs else None

    def _keeps(self, h: Hierarchy, x: np.ndarray) -> bool:
        """Whether ``x`` keeps every inequality to proxsuite's tolerance."""
        cx = h.inequality_matrix @ x
        return bool(np.all((cx >= h.lower - self.s.eps_abs) & (cx <= h.upper + self.s.eps_abs)))

    def _null_spaces(self, h: Hierarchy, n1: np.ndarray) -> tuple[list[_Level], np.ndarray]:
        """Each middle level's rows on the null space left above it, and the null space left to the last level
        (neither depends on the targets)."""
        levels, basis = [], n1
        for matrix, _ in h.tasks:
            if basis.shape[1] == 0:
                break  # nothing left to move: this level and those below are decided above
            projected = matrix @ basis
            factor = NullSpace(projected, self.s.rank_tolerance)
            levels.append(_Level(basis, projected, factor))
            basis = basis @ factor.basis
        return levels, basis

    @staticmethod
    def _middle_closed_form(h: Hierarchy, x1: np.ndarray, levels: list[_Level]) -> np.ndarray:
        """The middle levels by least squares on their null spaces, no inequality."""
        x = x1
        for level, (matrix, target) in zip(levels, h.tasks, strict=False):
            x = x + level.basis @ level.factor.solve(target - matrix @ x)
        return x

    def _last_closed_form(self, h: Hierarchy, x: np.ndarray, basis: np.ndarray) -> np.ndarray:
        """argmin_y 0.5 (x + B y)^T diag(d) (x + B y) + g^T (x + B y)."""
        if basis.shape[1] == 0:
            return np.zeros(0)
        hessian, gradient = self._last_terms(h, x, basis)
        _, y, _ = lapack.dposv(hessian, -gradient)
        return y

    @staticmethod
    def _last_terms(h: Hierarchy, x: np.ndarray, basis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The last level's Hessian and gradient in the coordinates y of ``x + basis @ y``."""
        weighted = h.last_hessian_diagonal[:, None] * basis
        return basis.T @ weighted, basis.T @ (h.last_hessian_diagonal * x + h.last_gradient)

    def _with_inequalities(self, h: Hierarchy, inequalities: _Inequalities, x: np.ndarray, levels: list[_Level],
                           last: np.ndarray, guess: np.ndarray, working: np.ndarray, base_feasible: bool
                           ) -> tuple[np.ndarray, str, tuple[int, ...]]:
        """Each middle level as a proxsuite QP in its null-space coordinates from level 1's point ``x`` (started at
        ``guess``, the closed-form optimum, on the rows in ``working`` first); the last level too, unless its
        closed form keeps every inequality. Below a solved level the bounds are widened to hold its optimum (by
        proxsuite's tolerance at most): a lower level cannot be made infeasible by an upper one's rounding.
        Returns x, the status and the levels that needed a QP."""
        qp_levels = []
        for k, (level, (matrix, target)) in enumerate(zip(levels, h.tasks, strict=False), start=2):
            residual = target - matrix @ x
            problem = self._level_qp(inequalities, x, level.basis, level.matrix.T @ level.matrix,
                                     -level.matrix.T @ residual, base_feasible)
            z, status, working = self._working_set_qp(problem, inequalities, working, level.basis.T @ (guess - x))
            qp_levels.append(k)
            if status != SOLVED:
                return x, status, tuple(qp_levels)
            x, base_feasible = x + level.basis @ z, True
        candidate = x + last @ self._last_closed_form(h, x, last)
        broken = inequalities.violation(candidate) > self.s.eps_abs
        if last.shape[1] == 0 or not broken.any():
            return candidate, SOLVED, tuple(qp_levels)
        problem = self._level_qp(inequalities, x, last, *self._last_terms(h, x, last), base_feasible)
        y, status, _ = self._working_set_qp(problem, inequalities, working | inequalities.grouped(broken), None)
        return x + last @ y, status, (*qp_levels, len(h.tasks) + 2)

    @staticmethod
    def _level_qp(inequalities: _Inequalities, x: np.ndarray, basis: np.ndarray, hessian: np.ndarray,
                  gradient: np.ndarray, keep_base: bool) -> _LevelQp:
        """The level's QP in the coordinates z of ``x + basis @ z`` (bounds widened to hold z = 0 if keep_base)."""
        cx = inequalities.matrix @ x
        lower, upper = inequalities.lower - cx, inequalities.upper - cx
        if keep_base:
            lower, upper = np.minimum(lower, 0.0), np.maximum(upper, 0.0)
        return _LevelQp(hessian, gradient, inequalities.matrix @ basis, lower, upper, keep_base)

    def _working_set_qp(self, problem: _LevelQp, inequalities: _Inequalities, working: np.ndarray,
                        guess: np.ndarray | None) -> tuple[np.ndarray, str, np.ndarray]:
        """The level's QP by proxsuite, on the rows in ``working`` first, adding those its optimum breaks until it
        breaks none: an optimum of fewer rows that keeps them all is the optimum of all (proxsuite's time grows
        with the rows). With ``keep_base`` a row this level cannot move (fixed above: its coefficients vanish on
        the null space, proxsuite took such rows for infeasibility) holds at any z and is left out."""
        g, lower, upper = problem.matrix, problem.lower, problem.upper
        if problem.keep_base:
            working = working & (np.sqrt(np.einsum("ij,ij->i", g, g)) > self.s.rank_tolerance * inequalities.row_norms)
        while True:
            z, status = self._qp(problem.hessian, problem.gradient, None, None, g[working], lower[working],
                                 upper[working], guess, feasible=problem.keep_base)
            if status != SOLVED:
                return z, status, working
            gz = g @ z
            broken = ((gz < lower - self.s.eps_abs) | (gz > upper + self.s.eps_abs)) & ~working
            if not broken.any():  # (a row in the working set holds to proxsuite's own tolerance)
                return z, status, working
            working = working | inequalities.grouped(broken)

    def least_slack(self, h: Hierarchy, inequalities: _Inequalities) -> tuple[np.ndarray, str]:
        """Level 1 alone: the x of least violation ``|E x - e|`` of the slack rows, the other rows of E and the
        inequalities hard (a QP over [x, s]: min |s|^2 s.t. E x - s = e, lower <= C x <= upper)."""
        m, n = h.equality_matrix.shape
        rows = np.flatnonzero(h.slack_rows)
        selector = np.zeros((m, rows.size))
        selector[rows, np.arange(rows.size)] = 1.0
        hessian = np.zeros((n + rows.size, n + rows.size))
        hessian[n:, n:] = np.eye(rows.size)
        a = np.hstack([h.equality_matrix, -selector])
        c = np.hstack([inequalities.matrix, np.zeros((inequalities.lower.size, rows.size))])
        xs, status = self._qp(hessian, np.zeros(n + rows.size), a, h.equality_target, c, inequalities.lower,
                              inequalities.upper, None)
        return xs[:n], status

    def _qp(self, hessian: np.ndarray, gradient: np.ndarray, a: np.ndarray | None, b: np.ndarray | None,
            c: np.ndarray, lower: np.ndarray, upper: np.ndarray, guess: np.ndarray | None, feasible: bool = False
            ) -> tuple[np.ndarray, str]:
        """One proxsuite solve, from ``guess`` (then from zero if that fails) or from zero; a QP object per shape.
        A QP known to be ``feasible`` is never called infeasible (proxsuite did, on faces the levels above left)."""
        shape = (gradient.size, 0 if a is None else a.shape[0], c.shape[0])
        qp = self._qps.get(shape)
        if qp is None:
            qp = self._qps[shape] = proxsuite.proxqp.dense.QP(*shape)
            qp.settings.eps_abs = self.s.eps_abs
            qp.settings.max_iter = self.s.max_iterations
            qp.settings.max_iter_in = self.s.max_inner_iterations
            qp.settings.verbose = False
        qp.settings.eps_primal_inf = 0.0 if feasible else self.s.eps_primal_infeasibility
        qp.settings.initial_guess = _NONE if guess is None else _WARM
        qp.init(hessian, gradient, a, b, c, lower, upper, compute_preconditioner=self.s.compute_preconditioner)
        if guess is None:
            qp.solve()
        else:
            qp.solve(guess, None, None)
            if qp.results.info.status != _SOLVED:  # from the closed form, a slow or stuck solve: once more from zero
                qp.settings.initial_guess = _NONE
                qp.init(hessian, gradient, a, b, c, lower, upper,
                        compute_preconditioner=self.s.compute_preconditioner)
                qp.solve()
        status = qp.results.info.status
        return np.asarray(qp.results.x, dtype=float), SOLVED if status == _SOLVED else str(status).split(".")[-1]
