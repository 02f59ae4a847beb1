"""proxsuite helpers shared by the MPC and the WBC."""

from __future__ import annotations

import numpy as np
import proxsuite

_WARM = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
_COLD = proxsuite.proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS


def cold_solve(qp: proxsuite.proxqp.dense.QP, h: np.ndarray, g: np.ndarray, a: np.ndarray | None,
               b: np.ndarray | None, c: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
    """Solve ``qp`` afresh from the equality-constrained initial guess, then go back to warm starts.

    Warm-started from a previous result, proxsuite can call a feasible QP primal infeasible; re-initialised
    with the same warm-start setting it starts from that result again and fails again.
    """
    qp.settings.initial_guess = _COLD
    qp.init(h, g, a, b, c, lower, upper)
    qp.solve()
    qp.settings.initial_guess = _WARM
