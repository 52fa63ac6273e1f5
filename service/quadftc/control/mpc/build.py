"""The CasADi functions one LyapunovMPC runs, and the key that says which configurations can share
them. The bounds are parameters of every function here, so they are not part of the key."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca

from quadftc.control.config import ControllerConfig
from quadftc.control.mpc.backend import Solvers
from quadftc.control.mpc.layout import Layout
from quadftc.control.mpc.nlp import nlp_expressions
from quadftc.control.mpc.sqp import sqp_function
from quadftc.control.mpc.types import BuildInfo


@dataclass(frozen=True)
class Built:
    sqp: ca.Function | None  # the fast solver (compiled or not), None for IPOPT
    info: BuildInfo | None  # how `sqp` was built, None for IPOPT
    ipopt: ca.Function | None  # the nlpsol, None for the fast solver
    cost: ca.Function  # (z, p) -> f
    cons: ca.Function  # (z, p) -> g


def build_key(cfg: ControllerConfig) -> tuple[Any, ...]:
    """Everything the built functions depend on (hashable)."""
    m = cfg.mpc
    nlp = (cfg.params, cfg.gains.lambda_p, cfg.outer_period, m.Np, m.Q, m.Rq, m.RT, m.quad_points)
    solver = (m.solver, m.codegen, m.max_iter, m.tol, m.hessian, m.qp_max_iter, m.line_search_steps)
    return (nlp, solver, m.ipopt_max_iter, m.hessian_shifts)


def build(cfg: ControllerConfig, solvers: Solvers) -> Built:
    """The solver for `cfg`, shared through `solvers` with every configuration of the same key."""
    return solvers.shared(build_key(cfg), lambda: _build(cfg, solvers))


def _build(cfg: ControllerConfig, solvers: Solvers) -> Built:
    lay = Layout(cfg.mpc.Np)
    z = ca.SX.sym("z", lay.nz)
    p = ca.SX.sym("p", lay.n_p)
    f, g = nlp_expressions(cfg, z, p)
    cost = ca.Function("mpc_cost", [z, p], [f])
    cons = ca.Function("mpc_cons", [z, p], [g])
    m = cfg.mpc
    if m.solver == "fast":
        fn = sqp_function(cfg)
        if m.codegen:
            fn, info = solvers.compile(fn)
        else:
            info = BuildInfo(False, "", "codegen disabled", 0.0)
        return Built(fn, info, None, cost, cons)
    opts: dict[str, Any] = {
        "print_time": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.tol": m.tol,
        "ipopt.max_iter": m.ipopt_max_iter,
    }
    ipopt = ca.nlpsol("mpc_ipopt", "ipopt", {"x": z, "p": p, "f": f, "g": g}, opts)
    return Built(None, None, ipopt, cost, cons)
