"""Multiple-shooting transcription of the transition TO (paper eq. 9 and 10) into a casadi NLP.

Built once per robot and parameter set (a ``TransitionProblem``); each solve only changes
numeric parameters (x_des, footholds, landing bar, clearance half-spaces) and bounds
(x0, which foot swings). A transition opens with a support phase of ``support_knots`` in which
the swing foot still stands and bears weight (four feet down, so the CoM can cross into the
next support triangle), then the foot lifts off, and over its last ``approach_knots`` it comes
straight down. Each foot that stands rolls across its bar by at most ``max_stance_roll_m`` (a
rigid ball foot turning with its calf). Per-stage functions are SX, mapped over the horizon; the NLP is MX with decision
variables interleaved stage by stage ``[x0, u0, x1, ..., xN]``, as fatrop
needs. State ``x = [h (6), p_b (3), euler_zyx (3), q_j (nj), chi (1)]``, input
``u = [f (4 x 3), v_j (nj)]``; the landing coparameter chi rides in the state (chi' = 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as cs
import numpy as np

from rebar_planner.core.robot import RobotModel
from rebar_planner.core.to.compile import compile_functions
from rebar_planner.core.to.parameters import TOParameters
from rebar_planner.core.to.symbolic import SymbolicRobot, euler_rate_matrix

N_LEGS = 4
FRICTION_ROWS = 4 * N_LEGS  # a 4-sided pyramid per foot: three stance feet, then the swing foot


@dataclass(frozen=True)
class StateLayout:
    """Index ranges of the TO state and input vectors."""

    nj: int

    @property
    def nx(self) -> int:
        return 6 + 6 + self.nj + 1

    @property
    def nu(self) -> int:
        return 3 * N_LEGS + self.nj

    momentum = slice(0, 6)
    base_position = slice(6, 9)
    base_euler = slice(9, 12)

    @property
    def joints(self) -> slice:
        return slice(12, 12 + self.nj)

    @property
    def coparameter(self) -> int:
        return 12 + self.nj

    forces = slice(0, 3 * N_LEGS)

    @property
    def joint_velocities(self) -> slice:
        return slice(3 * N_LEGS, 3 * N_LEGS + self.nj)


class TransitionProblem:
    """The NLP of eq. 9 for one robot: expression graphs built once, reused by every solve."""

    def __init__(self, robot: RobotModel, params: TOParameters, symbolic: SymbolicRobot | None = None) -> None:
        self.robot = robot
        self.params = params
        self.sym = symbolic if symbolic is not None else SymbolicRobot(robot)
        self.layout = StateLayout(robot.nj)
        self.N, self.M = params.knots, params.clearance_slots
        nx, nu = self.layout.nx, self.layout.nu
        # Global parameters: Q, R, Q_f, stance selection S (3x4), swing selector s (4),
        # stance foot targets (3x3), landing segment ends a, b, the swing foot's lift-off point, each foot's
        # rotation at the first knot (4 x 3x3) and the axis of the bar it stands on (4 x 3).
        self.n_global = 2 * nx + nu + 12 + 4 + 9 + 6 + 3 + 36 + 12
        functions, curvature = self._stage_functions()
        compiled = compile_functions(functions, robot.config.name, without_derivatives=curvature)
        self.compiled = compiled is not None
        self.stage_fn, self.knot_fn, self.terminal_fn, *self.curvature_fns = (
            compiled if compiled is not None else functions + curvature)
        self.nlp = self._build_nlp()

    # --- per-stage functions -------------------------------------------------------------

    def _split_global(self, gp: cs.SX) -> dict[str, cs.SX]:
        nx, nu = self.layout.nx, self.layout.nu
        sizes = {"Q": nx, "R": nu, "Qf": nx, "S": 12, "s": 4, "targets": 9, "a": 3, "b": 3, "lift_off": 3,
                 "rest_rotations": 36, "roll_axes": 12}
        out, i = {}, 0
        for name, n in sizes.items():
            out[name] = gp[i:i + n]
            i += n
        out["S"] = cs.reshape(out["S"], 3, N_LEGS)  # column-major: S[:, l] selects leg l
        out["targets"] = cs.reshape(out["targets"], 3, 3)  # column j: target of stance foot j
        return out

    def _stage_functions(self) -> tuple[list[cs.Function], list[cs.Function]]:
        """Stage, knot and terminal constraint functions, and the Hessians of their multiplier-weighted sums."""
        L, p = self.layout, self.params
        x, u = cs.SX.sym("x", L.nx), cs.SX.sym("u", L.nu)
        gp = cs.SX.sym("gp", self.n_global)
        planes = cs.SX.sym("planes", 4 * self.M)
        g = self._split_global(gp)
        h, pb, e, qj = x[L.momentum], x[L.base_position], x[L.base_euler], x[L.joints]
        f, vj = cs.reshape(u[L.forces], 3, N_LEGS), u[L.joint_velocities]
        feet = self.sym.feet(pb, e, qj).T  # (3, 4) foot-sphere centres
        contacts = feet - cs.DM([0.0, 0.0, self.robot.config.foot_radius_m]) @ cs.DM.ones(1, N_LEGS)
        com = self.sym.com(pb, e, qj)
        mass = self.sym.mass_kg
        h_dot = cs.vertcat(
            cs.sum2(f) + mass * cs.DM([0.0, 0.0, -p.gravity_mps2]),
            sum(cs.cross(contacts[:, leg] - com, f[:, leg]) for leg in range(N_LEGS)),
        )
        p_dot, omega = self.sym.base_velocity(pb, e, qj, h, vj)
        e_dot = cs.solve(euler_rate_matrix(e), omega)
        x_dot = cs.vertcat(h_dot, p_dot, e_dot, vj, 0.0)
        x_next = x + p.dt_s * x_dot
        mu = p.friction_coefficient / np.sqrt(2.0)  # pyramid inscribed in the cone
        f_stance = f @ g["S"].T  # (3, 3): column j = force of stance foot j

        def pyramid(force: cs.SX) -> cs.SX:
            return cs.vertcat(mu * force[2] - force[0], mu * force[2] + force[0],
                              mu * force[2] - force[1], mu * force[2] + force[1])

        # The stance feet's pyramids, then the swing foot's (it bears weight in the support phase).
        friction = cs.vertcat(*[pyramid(f_stance[:, j]) for j in range(3)], pyramid(f @ g["s"]))
        opts = {"cse": True, "is_diff_in": [True, True, False]}
        stage = cs.Function("to_stage", [x, u, gp], [x_next, friction], ["x", "u", "gp"], ["x_next", "friction"],
                            opts)
        swing = feet @ g["s"]
        stance = cs.vec(feet @ g["S"].T - g["targets"])
        plane_mat = cs.reshape(planes, 4, self.M)
        clearance = (swing.T @ plane_mat[:3, :]).T - plane_mat[3, :].T
        hold = swing - g["lift_off"]  # zero while the swing foot still stands (the support phase)
        chi = x[L.coparameter]
        landing = swing - (g["a"] + chi * (g["b"] - g["a"]))
        approach = landing[:2]  # zero while the swing foot comes straight down onto its landing point
        rolled = self._rolled_across_bars(pb, e, qj, g)
        roll = cs.vertcat(g["S"] @ rolled, cs.dot(g["s"], rolled))  # stance feet, then the swing foot
        knot = cs.Function("to_knot", [x, planes, gp], [stance, clearance, hold, approach, roll],
                           ["x", "planes", "gp"], ["stance", "clearance", "hold", "approach", "roll"], opts)
        terminal = cs.Function("to_terminal", [x, gp], [landing], ["x", "gp"], ["landing"],
                               {"cse": True, "is_diff_in": [True, False]})
        # Constraint curvature for the exact Lagrangian Hessian; friction is linear in u and adds none.
        lam_dynamics, lam_stance = cs.SX.sym("lam_dynamics", L.nx), cs.SX.sym("lam_stance", 9)
        lam_clearance, lam_landing = cs.SX.sym("lam_clearance", self.M), cs.SX.sym("lam_landing", 3)
        lam_hold, lam_approach = cs.SX.sym("lam_hold", 3), cs.SX.sym("lam_approach", 2)
        lam_roll = cs.SX.sym("lam_roll", N_LEGS)
        z = cs.vertcat(x, u)
        stage_curvature = cs.Function(
            "to_stage_curvature", [x, u, gp, lam_dynamics], [cs.hessian(cs.dot(lam_dynamics, x_next), z)[0]],
            ["x", "u", "gp", "lam"], ["hess"], {"cse": True})
        knot_lagrangian = (cs.dot(lam_stance, stance) + cs.dot(lam_clearance, clearance) + cs.dot(lam_hold, hold)
                           + cs.dot(lam_approach, approach) + cs.dot(lam_roll, roll))
        knot_curvature = cs.Function(
            "to_knot_curvature", [x, planes, gp, lam_stance, lam_clearance, lam_hold, lam_approach, lam_roll],
            [cs.hessian(knot_lagrangian, x)[0]],
            ["x", "planes", "gp", "lam_stance", "lam_clearance", "lam_hold", "lam_approach", "lam_roll"], ["hess"],
            {"cse": True})
        terminal_curvature = cs.Function(
            "to_terminal_curvature", [x, gp, lam_landing], [cs.hessian(cs.dot(lam_landing, landing), x)[0]],
            ["x", "gp", "lam"], ["hess"], {"cse": True})
        return [stage, knot, terminal], [stage_curvature, knot_curvature, terminal_curvature]

    def _rolled_across_bars(self, pb: cs.SX, e: cs.SX, qj: cs.SX, g: dict[str, cs.SX]) -> cs.SX:
        """(4,) how far (m) each foot sphere's centre has rolled across its bar since the first knot.

        A sphere of radius r rolling on a bar turns about the bar's axis a; its centre then moves r times
        the angle across the bar. The angle is a . vee(R R0^T), the small-angle rotation vector (world) of the
        foot's rotation R from its first-knot rotation R0.
        """
        rotations = self.sym.foot_rotations(pb, e, qj)
        radius = self.robot.config.foot_radius_m
        rolled = []
        for leg in range(N_LEGS):
            relative = rotations[:, 3 * leg:3 * leg + 3] @ cs.reshape(g["rest_rotations"][9 * leg:9 * leg + 9], 3, 3).T
            vee = 0.5 * cs.vertcat(relative[2, 1] - relative[1, 2], relative[0, 2] - relative[2, 0],
                                   relative[1, 0] - relative[0, 1])
            rolled.append(radius * cs.dot(g["roll_axes"][3 * leg:3 * leg + 3], vee))
        return cs.vertcat(*rolled)

    # --- the NLP --------------------------------------------------------------------------

    def _build_nlp(self) -> dict[str, cs.MX]:
        L, N, M = self.layout, self.N, self.M
        nx, nu = L.nx, L.nu
        X = [cs.MX.sym(f"x{k}", nx) for k in range(N + 1)]
        U = [cs.MX.sym(f"u{k}", nu) for k in range(N)]
        XDES = cs.MX.sym("xdes", nx, N + 1)
        PLANES = cs.MX.sym("planes", 4 * M, N + 1)
        GP = cs.MX.sym("gp", self.n_global)
        Xs, Us = cs.horzcat(*X[:N]), cs.horzcat(*U)
        x_next, friction = self.stage_fn.map(N, "serial")(Xs, Us, GP)
        stance, clearance, hold, approach, roll = self.knot_fn.map(N, "serial")(cs.horzcat(*X[1:]), PLANES[:, 1:],
                                                                                GP)
        landing = self.terminal_fn(X[N], GP)
        weights = self._weights(GP)
        cost = (cs.sum2(weights["Q"].T @ (Xs - XDES[:, :N]) ** 2) + cs.sum2(weights["R"].T @ Us ** 2)
                + weights["Qf"].T @ (X[N] - XDES[:, N]) ** 2)
        w, g = [], []
        self.g_kinds: list[tuple[str, int]] = []  # (kind, size) in constraint order
        for k in range(N):  # stage by stage, each opening with its gap-closing constraint (fatrop's layout)
            w += [X[k], U[k]]
            g += [X[k + 1] - x_next[:, k], friction[:, k]]
            self.g_kinds += [("dynamics", nx), ("friction", FRICTION_ROWS)]
            if k > 0:
                g += [stance[:, k - 1], clearance[:, k - 1], hold[:, k - 1], approach[:, k - 1], roll[:, k - 1]]
                self.g_kinds += [("stance", 9), ("clearance", M), ("hold", 3), ("approach", 2), ("roll", N_LEGS)]
        w.append(X[N])
        g += [stance[:, N - 1], clearance[:, N - 1], hold[:, N - 1], approach[:, N - 1], roll[:, N - 1], landing]
        self.g_kinds += [("stance", 9), ("clearance", M), ("hold", 3), ("approach", 2), ("roll", N_LEGS),
                         ("landing", 3)]
        self.n_w = N * (nx + nu) + nx
        self.p_sizes = (nx * (N + 1), 4 * M * (N + 1), self.n_global)
        self._gp_symbol = GP
        self.w_symbol = cs.vertcat(*w)
        self.p_symbol = cs.vertcat(cs.vec(XDES), cs.vec(PLANES), GP)
        return {"x": self.w_symbol, "p": self.p_symbol, "f": cost, "g": cs.vertcat(*g)}

    def _weights(self, gp) -> dict:
        nx, nu = self.layout.nx, self.layout.nu
        return {"Q": gp[0:nx], "R": gp[nx:nx + nu], "Qf": gp[nx + nu:2 * nx + nu]}

    def gauss_newton_hessian(self, upper_triangular: bool) -> cs.Function:
        """The cost's Hessian (constant: eq. 9 is a weighted sum of squares), constraint curvature dropped."""
        weights = self._weights(self._gp_symbol)
        N = self.N
        diag = cs.vertcat(*([weights["Q"], weights["R"]] * N), weights["Qf"])
        lam_f, lam_g = cs.MX.sym("lam_f"), cs.MX.sym("lam_g", self.nlp["g"].shape[0])
        # A proximal term keeps the steps short where the cost is flat (forces): a damped Gauss-Newton.
        H = cs.diag(2.0 * lam_f * diag + self.params.hessian_regularization)
        name = "triu_hess_gamma_x_x" if upper_triangular else "hess_gamma_x_x"
        return cs.Function("to_gauss_newton", [self.w_symbol, self.p_symbol, lam_f, lam_g], [H],
                           ["x", "p", "lam_f", "lam_g"], [name])

    def exact_hessian(self, upper_triangular: bool) -> cs.Function:
        """The Lagrangian's exact Hessian from the compiled per-stage curvature functions.

        Block diagonal in the interleaved variables ``[x0, u0, x1, ..., xN]``: stage k's block
        over (x_k, u_k) holds its dynamics curvature and knot k's stance and clearance
        curvature (the dynamics rows are ``x_{k+1} - x_next``, hence the minus sign); the last
        block holds knot N's and the landing constraint's.
        """
        L, N, M = self.layout, self.N, self.M
        nx, nu = L.nx, L.nu
        lam_f, lam_g = cs.MX.sym("lam_f"), cs.MX.sym("lam_g", self.nlp["g"].shape[0])
        rows = self.multiplier_rows()

        def columns(kind: str) -> cs.MX:  # (size, count): column j holds the multipliers of the j-th block
            index = rows[kind]
            return cs.reshape(lam_g[index.ravel().tolist()], index.shape[1], index.shape[0])

        stage_fn, knot_fn, terminal_fn = self.curvature_fns
        w_split = cs.vertsplit(self.w_symbol, [k * (nx + nu) for k in range(N)] + [N * (nx + nu), self.n_w])
        xdes_size, planes_size, _ = self.p_sizes
        planes = cs.reshape(self.p_symbol[xdes_size:xdes_size + planes_size], 4 * M, N + 1)
        X = [w[:nx] for w in w_split]
        U = [w[nx:] for w in w_split[:N]]
        gp = self._gp_symbol
        stage = cs.horzsplit(stage_fn.map(N, "serial")(cs.horzcat(*X[:N]), cs.horzcat(*U), gp, -columns("dynamics")),
                             nx + nu)
        knot = cs.horzsplit(knot_fn.map(N, "serial")(cs.horzcat(*X[1:]), planes[:, 1:], gp, columns("stance"),
                                                       columns("clearance"), columns("hold"), columns("approach"),
                                                       columns("roll")),
                            nx)
        terminal = terminal_fn(X[N], gp, columns("landing"))
        blocks = [stage[0]] + [stage[k] + cs.diagcat(knot[k - 1], cs.MX(nu, nu)) for k in range(1, N)]
        blocks.append(knot[N - 1] + terminal)
        weights = self._weights(gp)
        cost = cs.diag(2.0 * lam_f * cs.vertcat(*([weights["Q"], weights["R"]] * N), weights["Qf"])
                       + self.params.hessian_regularization)
        H = cs.diagcat(*blocks) + cost
        name = "triu_hess_gamma_x_x" if upper_triangular else "hess_gamma_x_x"
        return cs.Function("to_exact_hessian", [self.w_symbol, self.p_symbol, lam_f, lam_g],
                           [cs.triu(H) if upper_triangular else H], ["x", "p", "lam_f", "lam_g"], [name])

    def constraint_jacobian(self) -> cs.Function:
        """g and its Jacobian, assembled from the compiled per-stage Jacobians (ipopt's ``jac_g``).

        casadi's own ``jacobian(g, w)`` seeds the mapped stage functions with many directions
        and costs about three times the stage Jacobians themselves. Stage k's rows (its
        dynamics, friction, then knot k's stance and clearance) touch only ``[x_k, u_k, x_k+1]``.
        """
        L, N, M = self.layout, self.N, self.M
        nx, nu = L.nx, L.nu
        w_split = cs.vertsplit(self.w_symbol, [k * (nx + nu) for k in range(N)] + [N * (nx + nu), self.n_w])
        X = [w[:nx] for w in w_split]
        Xs, Us = cs.horzcat(*X[:N]), cs.horzcat(*[w[nx:] for w in w_split[:N]])
        xdes_size, planes_size, _ = self.p_sizes
        planes = cs.reshape(self.p_symbol[xdes_size:xdes_size + planes_size], 4 * M, N + 1)[:, 1:]
        gp = self._gp_symbol
        x_next, friction = self.stage_fn.map(N, "serial")(Xs, Us, gp)
        stance, clearance, hold, approach, roll = self.knot_fn.map(N, "serial")(cs.horzcat(*X[1:]), planes, gp)
        stage = self.stage_fn.jacobian().map(N, "serial")(
            x=Xs, u=Us, gp=gp, out_x_next=x_next, out_friction=friction)
        knot = self.knot_fn.jacobian().map(N, "serial")(
            x=cs.horzcat(*X[1:]), planes=planes, gp=gp, out_stance=stance, out_clearance=clearance, out_hold=hold,
            out_approach=approach, out_roll=roll)
        landing = self.terminal_fn(X[N], gp)
        landing_x = self.terminal_fn.jacobian()(x=X[N], gp=gp, out_landing=landing)["jac_landing_x"]

        def blocks(matrix: cs.MX, width: int) -> list[cs.MX]:
            return cs.horzsplit(matrix, width)

        dyn_x, dyn_u = blocks(stage["jac_x_next_x"], nx), blocks(stage["jac_x_next_u"], nu)
        fric_x, fric_u = blocks(stage["jac_friction_x"], nx), blocks(stage["jac_friction_u"], nu)
        stance_x, clear_x = blocks(knot["jac_stance_x"], nx), blocks(knot["jac_clearance_x"], nx)
        hold_x, approach_x = blocks(knot["jac_hold_x"], nx), blocks(knot["jac_approach_x"], nx)
        roll_x = blocks(knot["jac_roll_x"], nx)
        identity = cs.MX(cs.DM.eye(nx))
        rows, values = [], []
        for k in range(N):  # the constraint order of _build_nlp
            band = [cs.horzcat(-dyn_x[k], -dyn_u[k], identity),
                    cs.horzcat(fric_x[k], fric_u[k], cs.MX(FRICTION_ROWS, nx))]
            if k > 0:
                band += [cs.horzcat(stance_x[k - 1], cs.MX(9, nu + nx)), cs.horzcat(clear_x[k - 1], cs.MX(M, nu + nx)),
                         cs.horzcat(hold_x[k - 1], cs.MX(3, nu + nx)), cs.horzcat(approach_x[k - 1], cs.MX(2, nu + nx)),
                         cs.horzcat(roll_x[k - 1], cs.MX(N_LEGS, nu + nx))]
            band = cs.vertcat(*band)
            left, right = k * (nx + nu), self.n_w - (k + 1) * (nx + nu) - nx
            rows.append(cs.horzcat(cs.MX(band.shape[0], left), band, cs.MX(band.shape[0], right)))
            values += [X[k + 1] - x_next[:, k], friction[:, k]]
            values += [stance[:, k - 1], clearance[:, k - 1], hold[:, k - 1], approach[:, k - 1],
                       roll[:, k - 1]] if k else []
        last = cs.vertcat(stance_x[N - 1], clear_x[N - 1], hold_x[N - 1], approach_x[N - 1], roll_x[N - 1], landing_x)
        rows.append(cs.horzcat(cs.MX(last.shape[0], N * (nx + nu)), last))
        values += [stance[:, N - 1], clearance[:, N - 1], hold[:, N - 1], approach[:, N - 1], roll[:, N - 1], landing]
        return cs.Function("to_constraint_jacobian", [self.w_symbol, self.p_symbol],
                           [cs.vertcat(*values), cs.vertcat(*rows)], ["x", "p"], ["g", "jac_g_x"])

    def multiplier_rows(self) -> dict[str, np.ndarray]:
        """Rows of g by kind, (blocks, size): dynamics and friction per stage, stance, clearance, hold,
        approach and roll per knot 1..N, landing."""
        rows: dict[str, list[np.ndarray]] = {}
        start = 0
        for kind, size in self.g_kinds:
            rows.setdefault(kind, []).append(np.arange(start, start + size))
            start += size
        return {kind: np.array(index) for kind, index in rows.items()}

    # --- numeric helpers ------------------------------------------------------------------

    def constraint_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on g: equalities (dynamics, stance, landing) and ``>= 0`` (friction, clearance).

        Through the support phase (knots up to ``support_knots``) the swing foot holds its lift-off
        point and its force keeps to its pyramid; after lift-off its force is zero (variable bounds)
        and its pyramid rows are free. Over its last ``approach_knots`` it comes straight down: its
        horizontal position is its landing point's. Its clearance counts from lift-off: at touch-down it keeps
        ``landing_clearance_m`` from everything but its bar, and ``swing_clearance_m`` from everything
        while it is ``swing_clearance_knots`` from both ends of its flight. The stance feet, and the swing foot
        through the support phase, roll across their bars by at most ``max_stance_roll_m`` (0: free).
        """
        p = self.params
        lift_off = p.support_knots
        lbg, ubg = [], []
        stage = knot = 0  # friction rows come stage by stage 0 .. N-1, clearance and hold rows knot by knot 1 .. N
        for kind, size in self.g_kinds:
            lower, upper = np.zeros(size), np.full(size, np.inf)
            if kind in ("dynamics", "stance", "landing"):
                upper = np.zeros(size)
            elif kind == "friction":
                if stage >= lift_off:
                    lower[FRICTION_ROWS - 4:] = -np.inf
                stage += 1
            elif kind == "clearance":
                knot += 1
                if knot <= lift_off:
                    lower[:] = -np.inf  # the foot still stands on its lift-off bar
                elif knot == self.N:
                    lower[:] = p.landing_clearance_m
                elif lift_off + p.swing_clearance_knots <= knot <= self.N - p.swing_clearance_knots:
                    lower[:] = p.swing_clearance_m
            elif kind == "hold":
                if knot <= lift_off:
                    upper = np.zeros(size)
                else:
                    lower[:] = -np.inf
            elif kind == "roll":
                limit = p.max_stance_roll_m if p.max_stance_roll_m > 0.0 else np.inf
                lower[:], upper[:] = -limit, limit
                if knot > lift_off:
                    lower[-1], upper[-1] = -np.inf, np.inf  # the swing foot is off its bar
            elif kind == "approach":
                if self.N - p.approach_knots <= knot < self.N:  # the landing row holds at N itself
                    upper = np.zeros(size)
                else:
                    lower[:] = -np.inf
            lbg.append(lower)
            ubg.append(upper)
        return np.concatenate(lbg), np.concatenate(ubg)

    def pack(self, xs: np.ndarray, us: np.ndarray) -> np.ndarray:
        """Decision vector from states (N+1, nx) and inputs (N, nu)."""
        parts = []
        for k in range(self.N):
            parts += [xs[k], us[k]]
        parts.append(xs[self.N])
        return np.concatenate(parts)

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States (N+1, nx) and inputs (N, nu) from a decision vector."""
        nx, nu = self.layout.nx, self.layout.nu
        w = np.asarray(w, dtype=float).ravel()
        stride = nx + nu
        xs = np.array([w[k * stride:k * stride + nx] for k in range(self.N + 1)])
        us = np.array([w[k * stride + nx:(k + 1) * stride] for k in range(self.N)])
        return xs, us

    def parameter_vector(self, xdes: np.ndarray, planes: np.ndarray, stance_legs: list[int], swing_leg: int,
                         stance_targets: np.ndarray, landing_start: np.ndarray, landing_end: np.ndarray,
                         lift_off: np.ndarray, weights: tuple[np.ndarray, np.ndarray, np.ndarray],
                         rest_rotations: np.ndarray, roll_axes: np.ndarray) -> np.ndarray:
        """The NLP's numeric parameters; ``planes`` is (N+1, M, 4), targets (3, 3) and the swing
        foot's ``lift_off`` point foot-frame, m; ``rest_rotations`` (4, 3, 3) each foot's rotation at the first
        knot and ``roll_axes`` (4, 3) the unit axis of the bar it stands on, leg order."""
        S = np.zeros((3, N_LEGS))
        S[np.arange(3), stance_legs] = 1.0
        s = np.zeros(N_LEGS)
        s[swing_leg] = 1.0
        Q, R, Qf = weights
        # casadi reshapes column-major: S[:, l] is leg l; knot k's columns are xdes[k], planes[k].
        gp = np.concatenate([Q, R, Qf, S.ravel(order="F"), s, np.asarray(stance_targets, dtype=float).ravel(),
                             landing_start, landing_end, lift_off,
                             np.concatenate([np.asarray(r, dtype=float).ravel(order="F") for r in rest_rotations]),
                             np.asarray(roll_axes, dtype=float).ravel()])
        return np.concatenate([np.asarray(xdes, dtype=float).ravel(), np.asarray(planes, dtype=float).ravel(), gp])
