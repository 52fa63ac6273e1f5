"""The controller FMU's variables: the ONE table its modelDescription.xml and its C header of value
references (variables.h) are generated from (fmu_gen.py), as the plant's are from fmu_vars.py.

The inputs and outputs take the plant FMU's names where they are the same signal (p_x, ..., phi,
..., omega_z in; T1..T4 out), so a master connects the two FMUs name to name. The configuration's
values the generated functions take at run time (quadftc.control.casadi_tunable.Tunable: gains,
bounds, inertia, adapt, anti-windup) are parameters, set before initialization; what the MPC's NLP
was generated for (m, g, lambda_p, Delta, N, Np, the weights) and the arm length are reported as
calculated parameters, fixed at build time.
"""

from __future__ import annotations

from quadftc.control.casadi_tunable import Tunable
from quadftc.control.config import ControllerConfig
from quadftc.params import TABLE1
from quadftc.plant.fmu_vars import Causality, FmuVar, Row, Variability, VarType, make_table

CONTROLLER_IDENTIFIER = "QuadftcController"


def _vec3(prefix: str, causality: Causality, unit: str, what: str, start: float | None = None) -> list[Row]:
    variability: Variability = "continuous"
    value = 0.0 if causality == "input" and start is None else start
    return [(f"{prefix}{a}", causality, variability, value, unit, f"{what}, {a} component") for a in "xyz"]


def _fixed(name: str, value: float | int | bool, unit: str, what: str) -> Row:
    """A value of the configuration: a parameter if the generated functions take it at run time,
    else built in."""
    kind: VarType = "Boolean" if isinstance(value, bool) else "Integer" if isinstance(value, int) else "Real"
    if name in Tunable.names():
        return (name, "parameter", "fixed", value, unit, what, kind)
    return (name, "calculatedParameter", "fixed", value, unit, f"{what} (built into the generated C)", kind)


def _configuration_rows(cfg: ControllerConfig) -> list[Row]:
    gn, b, m = cfg.gains, cfg.bounds, cfg.mpc
    rows = [_fixed(p.name, float(getattr(cfg.params, p.name)), p.unit, f"{p.description} (Table 1)") for p in TABLE1]
    rows += [
        _fixed("Delta", cfg.dt, "s", "inner sampling period, the communication step"),
        _fixed("N", cfg.N, "1", "inner steps per outer (MPC) step"),
        _fixed("Np", m.Np, "1", "MPC prediction horizon in outer intervals"),
    ]
    for name in ("lambda_p", "lambda_q", "c_p", "c_q", "kappa_p", "kappa_p0", "kappa_q", "kappa_q0", "eps"):
        rows.append(_fixed(name, float(getattr(gn, name)), "1", f"gain {name} of Section 6.2"))
    rows += [
        _fixed("T_bar", b.T_bar, "N", "thrust bound (3a)"),
        _fixed("tau_bar", b.tau_bar, "N.m", "torque bound (3b)"),
        _fixed("q_bar", b.q_bar, "rad", "attitude bound (4)"),
        _fixed("sigma_T0_bar", b.sigma_T0_bar, "N", "thrust tightening (6a)"),
        _fixed("sigma_tau0_bar", b.sigma_tau0_bar, "N.m", "torque tightening (6b)"),
    ]
    rows += [_fixed(f"Q_{a}", float(v), "1", "MPC state weight (18a)") for a, v in zip("xyz", m.Q, strict=True)]
    rows += [_fixed(f"Rq_{a}", float(v), "1", "MPC attitude weight (18a)") for a, v in zip("xyz", m.Rq, strict=True)]
    rows += [
        _fixed("RT", m.RT, "1", "MPC thrust weight (18a)"),
        _fixed("mpc_max_iter", m.max_iter, "1", "SQP iterations per attempt"),
        _fixed("mpc_tol", m.tol, "1", "SQP KKT tolerance"),
        _fixed("mpc_feas_tol", m.feas_tol, "1", "feasibility check of every returned point"),
        _fixed("adapt", cfg.adapt, "1", "adaptive laws (17), (27) on"),
        _fixed("anti_windup", cfg.anti_windup, "1", "estimates held while the inputs saturate"),
    ]
    return rows


def _controller_rows(cfg: ControllerConfig) -> list[Row]:
    rows: list[Row] = [
        (
            "reference_spiral",
            "parameter",
            "fixed",
            False,
            "1",
            "fly the built-in paper spiral instead of the reference inputs pd_*, pd_dot_*, pd_ddot_*",
            "Boolean",
        )
    ]
    rows += _configuration_rows(cfg)
    # Inputs: the measured state (the plant FMU's output names), then the reference.
    rows += _vec3("p_", "input", "m", "measured position (inertial)")
    rows += _vec3("v_", "input", "m/s", "measured velocity (inertial)")
    rows += [
        ("phi", "input", "continuous", 0.0, "rad", "measured roll angle"),
        ("theta", "input", "continuous", 0.0, "rad", "measured pitch angle"),
        ("psi", "input", "continuous", 0.0, "rad", "measured yaw angle"),
    ]
    rows += _vec3("omega_", "input", "rad/s", "measured angular velocity (body)")
    rows += _vec3("pd_", "input", "m", "reference position p_d (unless reference_spiral)")
    rows += _vec3("pd_dot_", "input", "m/s", "reference velocity (unless reference_spiral)")
    rows += _vec3(
        "pd_ddot_", "input", "m/s2", "reference acceleration, held over the MPC horizon (unless reference_spiral)"
    )
    # Outputs: the rotor commands (the plant FMU's input names), the applied outer sample, the
    # estimates in use, the MPC's status.
    rows += [(f"T{i}", "output", "continuous", None, "N", f"thrust command of rotor {i}") for i in range(1, 5)]
    rows.append(("u_T", "output", "continuous", None, "N", "thrust command of the applied outer sample (19)"))
    rows += [
        ("phi_r", "output", "continuous", None, "rad", "attitude reference q^r of the applied outer sample, roll"),
        ("theta_r", "output", "continuous", None, "rad", "attitude reference q^r, pitch"),
        ("psi_r", "output", "continuous", None, "rad", "attitude reference q^r, yaw"),
    ]
    rows += _vec3("u_tau_", "output", "N.m", "applied torque command (29), saturated onto Omega_tau")
    rows += _vec3("pd_used_", "output", "m", "reference position at the last outer step")
    rows.append(("sigma_p_hat", "output", "continuous", None, "kg", "estimate of sigma_p in use"))
    rows += _vec3("sigma_p0_hat_", "output", "m/s2", "estimate of sigma_p0 in use")
    rows += _vec3("sigma_q_hat_", "output", "kg.m2", "estimate of sigma_q in use")
    rows += _vec3("sigma_q0_hat_", "output", "1/s", "estimate of sigma_q0 in use (rad/s2)")
    rows += [
        ("outer_updated", "output", "discrete", None, "1", "the outer loop ran at this step", "Boolean"),
        ("saturated", "output", "discrete", None, "1", "u_tau was scaled onto Omega_tau", "Boolean"),
        (
            "mpc_iterations",
            "output",
            "discrete",
            None,
            "1",
            "SQP iterations, all attempts",
            "Integer",
        ),
        ("mpc_success", "output", "discrete", None, "1", "the last solve converged to a feasible point", "Boolean"),
        ("mpc_fallback", "output", "discrete", None, "1", "the last solve applied the Lemma-1 point", "Boolean"),
        ("mpc_relaxed", "output", "discrete", None, "1", "(18e) was relaxed in the last solve", "Boolean"),
        ("mpc_retried", "output", "discrete", None, "1", "the warm-started attempt failed", "Boolean"),
        ("mpc_cost", "output", "continuous", None, "1", "cost (18a) at the applied point"),
        ("mpc_solve_ms", "output", "continuous", None, "ms", "wall time of the last outer step's solve"),
    ]
    return rows


def controller_variables(cfg: ControllerConfig) -> tuple[FmuVar, ...]:
    """The table for a controller FMU generated for `cfg`."""
    return make_table(_controller_rows(cfg))
