"""casadi NLP solvers for the transition TO: ipopt, SQP (sqpmethod + OSQP) and fatrop.

Each method gets one casadi solver per iteration budget, built on first use from the
``TransitionProblem``'s NLP. The Lagrangian Hessian is passed as ``hess_lag``: exact, from
the compiled per-stage curvature functions, or Gauss-Newton (the cost's constant Hessian).
ipopt also gets ``jac_g``, assembled from the compiled per-stage Jacobians. With
Gauss-Newton ipopt stops at a feasible point whose cost has settled (its acceptable-level
test), since the duals converge slowly without constraint curvature.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import casadi as cs
import numpy as np

from rebar_planner.core.to.parameters import TOParameters
from rebar_planner.core.to.transcription import TransitionProblem


@dataclass
class NlpOutcome:
    """What one NLP solve returned."""

    converged: bool
    status: str  # the solver's return code, for messages
    w: np.ndarray
    cost: float
    iterations: int
    lam_x: np.ndarray | None = None
    lam_g: np.ndarray | None = None
    infeasible: bool = False  # the solver proved the problem (locally) infeasible: no other attempt helps


# Return codes by which a solver reports a (locally) infeasible problem: ipopt's own code, casadi's unified one.
INFEASIBLE_RETURN_STATUSES = frozenset({"Infeasible_Problem_Detected"})
INFEASIBLE_UNIFIED_STATUS = "SOLVER_RET_INFEASIBLE"


def reports_infeasible(stats: dict) -> bool:
    """Whether a casadi solver's ``stats()`` say the problem is infeasible, by its return code (never message text)."""
    return (stats.get("return_status") in INFEASIBLE_RETURN_STATUSES
            or stats.get("unified_return_status") == INFEASIBLE_UNIFIED_STATUS)


class NlpSolvers:
    """Builds and caches casadi solvers for one problem."""

    def __init__(self, problem: TransitionProblem, params: TOParameters | None = None) -> None:
        self.problem = problem
        self.params = params if params is not None else problem.params  # solver settings (Hessian, tolerances)
        self._solvers: dict[tuple[str, int], cs.Function] = {}
        self._derivatives: dict[tuple, cs.Function] = {}  # shared by the solvers of every budget

    def _derivative(self, kind: str, upper_triangular: bool = False) -> cs.Function:
        """The problem's ``jac_g`` or ``hess_lag`` function, built once (each costs tens of ms)."""
        key = (kind, upper_triangular)
        if key not in self._derivatives:
            if kind == "jacobian":
                self._derivatives[key] = self.problem.constraint_jacobian()
            elif kind == "exact":
                self._derivatives[key] = self.problem.exact_hessian(upper_triangular)
            else:
                self._derivatives[key] = self.problem.gauss_newton_hessian(upper_triangular)
        return self._derivatives[key]

    def options(self, method: str, max_iterations: int) -> tuple[str, dict]:
        params = self.params
        tol, dual_tol = params.tolerance, params.dual_tolerance
        common = {"print_time": bool(os.environ.get("REBAR_TO_PRINT_LEVEL")), "calc_lam_p": False}
        exact = params.hessian == "exact"
        if method == "ipopt":
            # Both derivatives given: casadi's own would cost a third of each iteration and
            # 80 ms per solver built (one per iteration budget).
            common["hess_lag"] = self._derivative(params.hessian, upper_triangular=True)
            common["jac_g"] = self._derivative("jacobian")
            ipopt = {"max_iter": max_iterations, "print_level": int(os.environ.get("REBAR_TO_PRINT_LEVEL", "0")),
                     "sb": "yes", "tol": dual_tol, "dual_inf_tol": dual_tol, "compl_inf_tol": 1e-4,
                     "constr_viol_tol": tol, "mu_strategy": "adaptive", "mu_init": 1e-3,
                     # The primal iterate starts where it is given; bound multipliers (zero unless a
                     # previous round passes its own) start at ipopt's default 1e-3: at 1e-6 the
                     # first steps crawl (a fifth more iterations on the case1 lead).
                     "warm_start_init_point": "yes", "warm_start_bound_push": 1e-6,
                     "warm_start_mult_bound_push": 1e-3}
            if not exact:
                # Gauss-Newton is slow in the duals: accept a feasible point whose cost has settled.
                ipopt.update({"acceptable_iter": 3, "acceptable_tol": 1e6, "acceptable_dual_inf_tol": 1e10,
                              "acceptable_constr_viol_tol": tol, "acceptable_compl_inf_tol": 1e-3,
                              "acceptable_obj_change_tol": 1e-5})
            return "ipopt", {**common, "ipopt": ipopt}
        if method == "sqp":
            common["hess_lag"] = self._derivative(params.hessian, upper_triangular=False)
            if exact:  # OSQP needs a convex QP (eigen-clip and eigen-reflect crash casadi 3.8.2 here)
                common.update({"convexify_strategy": "regularize", "convexify_margin": 1e-6})
            # OSQP was the fastest of casadi's QP plugins on this QP (proxqp about 10x slower).
            return "sqpmethod", {**common, "max_iter": max_iterations, "print_header": False, "print_iteration": False,
                                 "print_status": False, "tol_pr": tol, "tol_du": dual_tol, "min_step_size": 1e-12,
                                 "qpsol": "osqp",
                                 "qpsol_options": {"error_on_fail": False, "print_time": False,
                                                   "warm_start_primal": True, "warm_start_dual": True,
                                                   "osqp": {"eps_abs": 1e-6, "eps_rel": 1e-6, "max_iter": 4000,
                                                            "polish": True, "verbose": False}}}
        if method == "fatrop":
            if self.problem.compiled:
                raise ValueError("solver 'fatrop' differentiates the NLP twice itself (its casadi plugin takes no "
                                 "hess_lag), which the compiled stage functions do not support; use ipopt or sqp, "
                                 "or run with REBAR_TO_NO_COMPILE=1 (interpreted, slow)")
            lbg, ubg = self.problem.constraint_bounds()
            return "fatrop", {**common, "structure_detection": "auto", "expand": False,
                              "equality": [bool(v) for v in lbg == ubg],
                              "fatrop": {"max_iter": max_iterations, "print_level": 0, "tol": tol}}
        raise ValueError(f"unknown solver {method!r}; expected sqp, ipopt or fatrop")

    def solver(self, method: str, max_iterations: int) -> cs.Function:
        key = (method, max_iterations)
        if key not in self._solvers:
            plugin, opts = self.options(method, max_iterations)
            self._solvers[key] = cs.nlpsol(f"to_{method}", plugin, self.problem.nlp, opts)
        return self._solvers[key]

    def solve(self, method: str, w0: np.ndarray, p: np.ndarray,
              bounds: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], max_iterations: int,
              previous: NlpOutcome | None = None) -> NlpOutcome:
        """Solve from ``w0``; ``previous`` (same problem) also warm-starts the multipliers."""
        lbw, ubw, lbg, ubg = bounds
        solver = self.solver(method, max_iterations)
        args = {"x0": np.clip(w0, lbw, ubw), "p": p, "lbx": lbw, "ubx": ubw, "lbg": lbg, "ubg": ubg}
        if previous is not None and previous.lam_g is not None:
            args.update(lam_x0=previous.lam_x, lam_g0=previous.lam_g)
        sol = solver(**args)
        stats = solver.stats()
        return NlpOutcome(bool(stats.get("success", False)), str(stats.get("return_status", "")),
                          np.array(sol["x"]).ravel(), float(sol["f"]), int(stats.get("iter_count", 0)),
                          np.array(sol["lam_x"]).ravel(), np.array(sol["lam_g"]).ravel(), reports_infeasible(stats))
