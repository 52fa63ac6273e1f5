"""MPC benchmark: the fast SQP against a plain CasADi Opti + IPOPT formulation of the same
problem (18), side by side on the same realistic instances.

Instances are recorded from a closed-loop flight of the paper scenario (spiral, fault at 15 s)
with a small numpy model of eq. (1) written here (so the benchmark needs no FMU), plus a sweep
of perturbed copies (larger errors, other estimates) to exercise the solver off the nominal path.

Per instance, with time.perf_counter_ns around one whole solve (set-up, solver, checks):
  * fast: LyapunovMPC(solver="fast"), warm-started from the previous instance's solution as in
    closed loop (the perturbed sweep starts cold, from the Lemma-1 point);
  * ipopt: casadi.Opti with the same cost and constraints, IPOPT (tol 1e-9), started from the
    Lemma-1 point: the plain formulation the fast solver must beat;
  * ipopt_nlpsol: the controller's own IPOPT option (nlpsol, same start), for reference.
Reports median / p99 / max [ms], iterations, failures, the speed-up (ipopt median / fast median)
and the largest relative difference of the optimal cost. Garbage collection is paused while
timing. Run: quadftc bench mpc [--quick] [--json FILE]
"""

from __future__ import annotations

import gc
import os
import platform
import time
from contextlib import contextmanager
from dataclasses import dataclass

import casadi as ca
import numpy as np

from quadftc.codegen import SOLVERS
from quadftc.control.config import ControllerConfig
from quadftc.control.controller import DualRateController
from quadftc.control.geometry import thrust_direction
from quadftc.control.mpc import Layout, LyapunovMPC, MPCProblem, bound_vectors, nlp_expressions
from quadftc.control.reference import PaperSpiral

TARGETS = {"median_ms": 0.2, "p99_ms": 1.0, "speedup": 20.0}


# ------------------------------------------------------------------------------------------
# Instances
# ------------------------------------------------------------------------------------------
def _rk4_plant_step(x: np.ndarray, T: float, tau: np.ndarray, cfg: ControllerConfig, dt: float, n: int = 4):
    """eq. (1): p_dot = v, m v_dot = -m g e3 + r(q) T, q_dot = omega, I omega_dot = -omega x I omega + tau."""
    prm, inertia = cfg.params, cfg.params.inertia

    def f(x):
        w = x[9:12]
        acc = thrust_direction(x[6:9]) * (T / prm.m) - np.array([0.0, 0.0, prm.g])
        return np.concatenate([x[3:6], acc, w, (tau - np.cross(w, inertia * w)) / inertia])

    h = dt / n
    for _ in range(n):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def record_flight(cfg: ControllerConfig, duration: float, fault_at: float = 15.0) -> list[MPCProblem]:
    """The MPC instances met by the controller flying the paper scenario: spiral from
    p(0) = [11, 0, 20], v(0) = [0, 2, 0]; from `fault_at` on +1 N on rotors 1 and 4 and a 10 %
    loss on forces and torques (T = 0.9 u_T + 2 N)."""
    ref = PaperSpiral()
    ctrl = DualRateController(cfg, ref, solvers=SOLVERS)
    M = cfg.params.allocation
    bias = M @ np.array([1.0, 0.0, 0.0, 1.0])
    x = np.array([11.0, 0.0, 20.0, 0.0, 2.0, 0.0, 0, 0, 0, 0, 0, 0])
    problems = []
    horizon = np.arange(cfg.mpc.Np) * cfg.outer_period
    for k in range(int(round(duration / cfg.dt))):
        t = k * cfg.dt
        step = ctrl.step(k, x[0:3], x[3:6], x[6:9], x[9:12])
        if step.outer_updated:  # the instance the outer loop just solved
            s = ctrl.latest_outer
            assert s is not None  # set by every outer step
            _, _, pdd = ref.eval_many(t + horizon)
            problems.append(MPCProblem(s.e_p, s.e_v, s.sigma_p, s.sigma_p0, pdd))
        w = M @ step.rotors
        if t >= fault_at:
            w = 0.9 * w + bias
        x = _rk4_plant_step(x, float(w[0]), w[1:], cfg, cfg.dt)
    return problems


def perturbed(problems: list[MPCProblem], n: int, seed: int = 0) -> list[MPCProblem]:
    """Copies of recorded instances with larger errors (x1..x20) and other estimates (+-3 %)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        base = problems[int(rng.integers(len(problems)))]
        scale = float(np.exp(rng.uniform(0.0, np.log(20.0))))
        out.append(
            MPCProblem(
                e_p=base.e_p * scale + rng.normal(0, 0.005, 3),
                e_v=base.e_v * scale + rng.normal(0, 0.01, 3),
                sigma_p=base.sigma_p * (1 + rng.uniform(-0.03, 0.03)),
                sigma_p0=base.sigma_p0 + rng.normal(0, 0.05, 3),
                pdd=base.pdd,
            )
        )
    return out


# ------------------------------------------------------------------------------------------
# The baseline: a plain Opti formulation of the same NLP
# ------------------------------------------------------------------------------------------
@dataclass
class OptiBaseline:
    """casadi.Opti with the cost and constraints of mpc.nlp_expressions, solved by IPOPT."""

    cfg: ControllerConfig

    def __post_init__(self) -> None:
        lay = Layout(self.cfg.mpc.Np)
        opti = ca.Opti()
        self.z = opti.variable(lay.nz)
        self.p = opti.parameter(lay.n_p)
        f, g = nlp_expressions(self.cfg, self.z, self.p)
        lbx, ubx, _, ubg = bound_vectors(self.cfg)
        opti.minimize(f)
        opti.subject_to(g <= ubg)
        u_T = lay.thrusts
        opti.subject_to(opti.bounded(lbx[u_T], self.z[u_T], ubx[u_T]))
        opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": self.cfg.mpc.tol})
        self.opti = opti

    def solve(self, pvec: np.ndarray, z0: np.ndarray) -> tuple[bool, float, int, np.ndarray]:
        self.opti.set_value(self.p, pvec)
        self.opti.set_initial(self.z, z0)
        sol = self.opti.solve_limited()  # returns on failure too; success from the stats
        st = self.opti.stats()
        return bool(st["success"]), float(sol.value(self.opti.f)), int(st["iter_count"]), np.asarray(sol.value(self.z))


# ------------------------------------------------------------------------------------------
# Timing
# ------------------------------------------------------------------------------------------
def _summary(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms, dtype=float)
    return {
        "median_ms": float(np.median(a)),
        "p99_ms": float(np.percentile(a, 99)),
        "max_ms": float(np.max(a)),
        "mean_ms": float(np.mean(a)),
        "n": int(a.size),
    }


def _time_fast(mpc: LyapunovMPC, chains: list[list[MPCProblem]], repeats: int):
    ms, its, costs, fails, fallbacks = [], [], [], 0, 0
    for r in range(repeats):
        for chain in chains:
            warm = None
            for prob in chain:
                t0 = time.perf_counter_ns()
                sol, warm = mpc.solve(prob, warm)
                ms.append((time.perf_counter_ns() - t0) / 1e6)
                if r == 0:
                    its.append(sol.stats.iterations)
                    costs.append(sol.stats.cost if sol.stats.success else np.nan)
                    fails += not sol.stats.success
                    fallbacks += sol.stats.fallback
    return ms, its, costs, fails, fallbacks


@contextmanager
def _gc_paused():
    """No garbage collection pauses inside the timed solves."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def _warm_up(fast: LyapunovMPC, ipopt: LyapunovMPC, opti: OptiBaseline, problems: list[MPCProblem]) -> None:
    """First calls map the compiled library and allocate: keep them out of the timings."""
    for prob in problems:
        fast.solve(prob)
        ipopt.solve(prob)
        prep = fast.prepare(prob)
        opti.solve(prep.pvec, prep.z_lemma)


def _time_ipopt(fast: LyapunovMPC, ipopt: LyapunovMPC, opti: OptiBaseline, instances: list[MPCProblem]):
    """Each instance cold from the Lemma-1 point: once by Opti + IPOPT, once by the controller's nlpsol."""
    o_ms, o_its, o_cost, o_fail = [], [], [], 0
    n_ms, n_cost, n_fail = [], [], 0
    for prob in instances:
        prep = fast.prepare(prob)
        t1 = time.perf_counter_ns()
        ok, cost, it, _ = opti.solve(prep.pvec, prep.z_lemma)
        o_ms.append((time.perf_counter_ns() - t1) / 1e6)
        o_its.append(it)
        o_cost.append(cost if ok else np.nan)
        o_fail += not ok
        t1 = time.perf_counter_ns()
        sol, _ = ipopt.solve(prob)
        n_ms.append((time.perf_counter_ns() - t1) / 1e6)
        n_cost.append(sol.stats.cost if sol.stats.success else np.nan)
        n_fail += not sol.stats.success
    return (o_ms, o_its, o_cost, o_fail), (n_ms, n_cost, n_fail)


def _rel_diff(a, b) -> float:
    """Largest |a - b| / |b| over the instances both solved."""
    a, b = np.asarray(a), np.asarray(b)
    ok = np.isfinite(a) & np.isfinite(b)
    if not ok.any():
        return float("nan")
    return float(np.max(np.abs(a[ok] - b[ok]) / np.maximum(np.abs(b[ok]), 1e-12)))


def _fast_doc(ms, its, flight_cost, fails: int, fallbacks: int, fast: LyapunovMPC, build_s: float) -> dict:
    """The fast solver's timings, iterations, failures and how its solver was built."""
    return {
        **_summary(ms),
        "iterations_median": float(np.median(its)),
        "iterations_max": int(np.max(its)),
        "failures": int(fails),
        "fallbacks": int(fallbacks),
        "failures_on_flight": int(sum(np.isnan(flight_cost))),
        "compiled": bool(fast.build_info and fast.build_info.compiled),
        "build_s": build_s,
    }


def _machine() -> dict:
    return {
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "casadi": ca.__version__,  # type: ignore[attr-defined]  # set at import, absent from the stubs
    }


def run(quick: bool = False) -> dict:
    """Fast SQP vs Opti + IPOPT on recorded and perturbed instances of (18)."""
    cfg = ControllerConfig.paper()
    t0 = time.perf_counter()
    fast = LyapunovMPC(cfg, SOLVERS)  # builds (and compiles, once per machine) the fast solver
    build_s = time.perf_counter() - t0
    ipopt = LyapunovMPC(cfg.with_solver("ipopt"), SOLVERS)
    opti = OptiBaseline(cfg)

    flight = record_flight(cfg, duration=6.0 if quick else 30.0, fault_at=3.0 if quick else 15.0)
    sweep = perturbed(flight, 30 if quick else 300)
    chains = [flight] + [[p] for p in sweep]  # the flight is solved warm-started, the sweep cold
    repeats = 1 if quick else 3

    _warm_up(fast, ipopt, opti, flight[:5])
    with _gc_paused():
        f_ms, f_its, f_cost, f_fail, f_fb = _time_fast(fast, chains, repeats)
        (o_ms, o_its, o_cost, o_fail), (n_ms, n_cost, n_fail) = _time_ipopt(fast, ipopt, opti, flight + sweep)

    fast_res = _fast_doc(f_ms, f_its, f_cost[: len(flight)], f_fail, f_fb, fast, build_s)
    opti_res = {**_summary(o_ms), "iterations_median": float(np.median(o_its)), "failures": int(o_fail)}
    nlpsol_res = {**_summary(n_ms), "failures": int(n_fail)}
    result = {
        "what": "MPC (18) solve: fast SQP vs CasADi Opti + IPOPT, same instances",
        "machine": _machine(),
        "instances": {"flight": len(flight), "perturbed": len(sweep), "repeats_fast": repeats},
        "fast": fast_res,
        "ipopt": opti_res,
        "ipopt_nlpsol": nlpsol_res,
        **_comparison(fast_res, opti_res, nlpsol_res, f_cost, o_cost, n_cost, len(flight)),
        "targets": TARGETS,
    }
    result["meets_targets"] = _meets_targets(fast_res, result["speedup"])
    return result


def _comparison(fast_res, opti_res, nlpsol_res, f_cost, o_cost, n_cost, n_flight: int) -> dict:
    """Speed-ups of the fast solver and how far its optima lie from IPOPT's."""
    return {
        "speedup": opti_res["median_ms"] / fast_res["median_ms"],
        "speedup_vs_nlpsol": nlpsol_res["median_ms"] / fast_res["median_ms"],
        "max_cost_rel_diff": _rel_diff(f_cost, o_cost),
        "max_cost_rel_diff_flight": _rel_diff(f_cost[:n_flight], o_cost[:n_flight]),
        "max_cost_rel_diff_nlpsol": _rel_diff(f_cost, n_cost),
        # signed: > 0 where the fast solver's optimum is worse than IPOPT's
        "max_cost_rel_excess_over_ipopt": _rel_diff(np.maximum(f_cost, o_cost), o_cost),
    }


def _meets_targets(fast_res: dict, speedup: float) -> bool:
    return bool(
        fast_res["median_ms"] <= TARGETS["median_ms"]
        and fast_res["p99_ms"] <= TARGETS["p99_ms"]
        and speedup >= TARGETS["speedup"]
    )


def summary_lines(res: dict) -> list[str]:
    f, o, n = res["fast"], res["ipopt"], res["ipopt_nlpsol"]
    inst = res["instances"]
    return [
        f"MPC (18), {inst['flight']} flight + {inst['perturbed']} perturbed instances",
        f"  fast SQP      median {f['median_ms']:.3f} ms  p99 {f['p99_ms']:.3f} ms  max {f['max_ms']:.3f} ms"
        f"  iterations {f['iterations_median']:.0f} (max {f['iterations_max']})  failures {f['failures']}"
        f" ({f['failures_on_flight']} on the flight)  compiled {f['compiled']}",
        f"  Opti + IPOPT  median {o['median_ms']:.3f} ms  p99 {o['p99_ms']:.3f} ms  max {o['max_ms']:.3f} ms"
        f"  iterations {o['iterations_median']:.0f}  failures {o['failures']}",
        f"  nlpsol IPOPT  median {n['median_ms']:.3f} ms  p99 {n['p99_ms']:.3f} ms  failures {n['failures']}",
        f"  speed-up {res['speedup']:.1f}x (vs nlpsol IPOPT {res['speedup_vs_nlpsol']:.1f}x)"
        f"  max relative cost difference {res['max_cost_rel_diff']:.1e}"
        f" (flight {res['max_cost_rel_diff_flight']:.1e})",
        f"  targets median <= {res['targets']['median_ms']} ms, p99 <= {res['targets']['p99_ms']} ms,"
        f" speed-up >= {res['targets']['speedup']}x: {'met' if res['meets_targets'] else 'NOT met'}",
    ]
