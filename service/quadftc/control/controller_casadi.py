"""Every CasADi function one step of the paper's controller runs, for one configuration: the set
a code generator turns into one C file (a controller FMU's maths; its glue keeps only the FMI
plumbing and the control flow of DualRateController: the outer loop every N steps with the
shifted warm start first, the Lemma-1 start second and the fallback last, then the inner loop).
"""

from __future__ import annotations

import casadi as ca

from quadftc.control.config import ControllerConfig
from quadftc.control.inner_casadi import inner_step_function, reference_derivatives_function
from quadftc.control.mpc.sqp import sqp_function
from quadftc.control.outer_casadi import (
    check_function,
    cost_function,
    outer_finish_function,
    outer_prepare_function,
    warm_shift_function,
)
from quadftc.control.reference import PaperSpiral
from quadftc.control.reference_casadi import spiral_function, spiral_horizon_function


def controller_functions(
    cfg: ControllerConfig, spiral: PaperSpiral | None = None, tunable: bool = False
) -> tuple[ca.Function, ...]:
    """The functions, each named quadftc_* (their C names): the spiral reference and its horizon,
    the outer step's preparation, warm-start shift, SQP, check, cost and finish, then Remark 3's
    differences and the inner step (the mixer included). With `tunable`, the preparation, check,
    finish and inner step take the `config` vector of quadftc.control.casadi_tunable last."""
    if cfg.kind != "lmpc":
        raise ValueError(f"controller_functions: the {cfg.kind!r} controller has no MPC to generate")
    if cfg.mpc.solver != "fast":
        raise ValueError("controller_functions: only the fast solver (the SQP) generates C; IPOPT does not")
    ref = spiral if spiral is not None else PaperSpiral()
    return (
        spiral_function(ref),
        spiral_horizon_function(cfg, ref),
        outer_prepare_function(cfg, tunable=tunable),
        warm_shift_function(cfg),
        sqp_function(cfg),
        check_function(cfg, tunable=tunable),
        cost_function(cfg),
        outer_finish_function(cfg, tunable=tunable),
        reference_derivatives_function(cfg),
        inner_step_function(cfg, tunable=tunable),
    )
