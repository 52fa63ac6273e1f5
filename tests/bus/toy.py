"""The numpy plant and a toy dual-rate controller, for testing the bus without the FMU or the MPC.

reference_quadrotor / toy_factory: the project's one numpy quadrotor, quadftc.plant.reference,
with one RK4 step per sample.

toy_outer / toy_inner: a PD position loop giving (q_r, u_T) every N steps and a PD attitude loop
mixed to rotor thrusts every step. Plain numpy, deterministic, stable on the default set-point
flight; the numbers mean nothing beyond that.

fly_inprocess() is the reference: the same plant and controller in one loop, in the order the
lock-step protocol uses (faults due at k, outer if k % N == 0, inner, step).

serve_toy_plant / fly_toy_controller are process entry points (multiprocessing spawn): a spawned
child imports this module by name, through the sys.path the test process hands it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace

import numpy as np

from quadftc.bus import codec
from quadftc.bus.ctrl_node import ControllerRun, wait_for_plant
from quadftc.bus.lockstep import FaultsAt, InnerFn, OuterFn, split_inner
from quadftc.bus.messages import Estimates, FaultCommand, MPCStats, OuterSample, RotorCommand, RunRequest
from quadftc.bus.plant_node import serve_plant
from quadftc.bus.session import BusConfig, open_session
from quadftc.params import INNER_PERIOD_S as DT_DEFAULT
from quadftc.params import OUTER_EVERY as N_DEFAULT
from quadftc.params import QuadrotorParams
from quadftc.plant.interface import Faults, InitialState, PlantState
from quadftc.plant.reference import ReferenceOptions, ReferenceQuadrotor


def reference_quadrotor(dt: float = DT_DEFAULT, initial: InitialState | None = None) -> ReferenceQuadrotor:
    """The project's numpy quadrotor with one RK4 step per sample (h = dt): coarse, but every
    flight here compares a bus run with the in-process loop on the same model, and it stays fast."""
    return ReferenceQuadrotor(dt, initial=initial, options=ReferenceOptions(h=dt))


def toy_factory(request: RunRequest) -> ReferenceQuadrotor:
    """lockstep.PlantFactory for the reference plant."""
    return reference_quadrotor(request.dt, request.initial)


@dataclass(frozen=True)
class ToyGains:
    setpoint: tuple[float, float, float] = (1.0, -0.5, 1.0)  # [m]
    kp: float = 1.2
    kd: float = 2.2
    kq: float = 30.0
    kw: float = 10.0
    tilt_max: float = 0.3  # [rad]


@dataclass
class ToyController:
    """toy_outer + toy_inner with their (small) state: the outer loop keeps a crude estimate."""

    dt: float = DT_DEFAULT
    gains: ToyGains = field(default_factory=ToyGains)
    params: QuadrotorParams = field(default_factory=QuadrotorParams)

    def __post_init__(self):
        self._Minv = np.linalg.inv(self.params.allocation)
        self._sigma_p = self.params.m
        self._sigma_q = np.zeros(3)

    def outer(self, k: int, t: float, p: np.ndarray, v: np.ndarray) -> OuterSample:
        g, m, G = self.params.g, self.params.m, self.gains
        e = np.asarray(G.setpoint) - p
        a = G.kp * e - G.kd * v
        theta = float(np.clip(a[0] / g, -G.tilt_max, G.tilt_max))
        phi = float(np.clip(-a[1] / g, -G.tilt_max, G.tilt_max))
        u_T = m * (g + a[2])
        s_p = v - 0.5 * e
        self._sigma_p = self._sigma_p + 1e-3 * float(s_p[2])  # a made-up "adaptation", deterministic
        stats = MPCStats(success=True, iterations=k % 7, solve_ms=0.0, cost=float(e @ e))
        return OuterSample(
            k=k,
            t=t,
            q_r=np.array([phi, theta, 0.0]),
            u_T=u_T,
            sigma_p=self._sigma_p,
            sigma_p0=np.zeros(3),
            s_p=s_p,
            stats=stats,
        )

    def inner(self, k: int, q: np.ndarray, omega: np.ndarray, outer: OuterSample):
        G = self.gains
        tau = self.params.inertia * (G.kq * (outer.q_r - q) - G.kw * omega)
        self._sigma_q = self._sigma_q + 1e-4 * (q - outer.q_r)
        rotors = self._Minv @ np.concatenate(((outer.u_T,), tau))
        est = Estimates(
            k=k,
            t=outer.t + (k - outer.k) * self.dt,
            sigma_p=outer.sigma_p,
            sigma_p0=outer.sigma_p0,
            sigma_q=self._sigma_q,
            sigma_q0=np.zeros(3),
        )
        return rotors, est


@dataclass(frozen=True)
class InprocessResult:
    states: tuple[PlantState, ...]
    commands: tuple[RotorCommand, ...]
    outers: tuple[OuterSample, ...]


def fly_inprocess(
    plant, outer: OuterFn, inner: InnerFn, N: int, n_steps: int, faults_at: FaultsAt | None = None, schedule: tuple = ()
) -> InprocessResult:
    """The reference loop (no transport). `schedule`: FaultCommands as in a RunRequest."""
    pending = sorted(schedule, key=lambda f: f.at_k)
    fkey = Faults().key()
    state = plant.state()
    states, cmds, outers = [state], [], []
    latest = None
    for k in range(n_steps):
        if faults_at is not None:
            f = faults_at(k)
            key = f.key()
            if key != fkey:
                pending.append(FaultCommand(at_k=k, faults=f))
                fkey = key
        if k % N == 0:
            latest = outer(k, state.t, state.p, state.v)
            outers.append(latest)
        cmd, _ = split_inner(inner(k, state.q, state.omega, latest), k, state.t)
        cmds.append(cmd)
        due = sorted((f for f in pending if f.at_k <= k), key=lambda f: f.at_k)
        if due:
            pending = [f for f in pending if f.at_k > k]
            plant.set_faults(due[-1].faults)
        state = plant.step(cmd.rotors)
        states.append(state)
    return InprocessResult(tuple(states), tuple(cmds), tuple(outers))


def paper_like_faults(k_fault: int) -> FaultsAt:
    """A fault schedule: the paper's rotor bias and 10 % loss from k_fault on, plus a 5-step gust."""
    fault = Faults(bias=np.array([1.0, 0.0, 0.0, 1.0]), sigma_T=0.9, sigma_tau=np.full(3, 0.9))

    def at(k: int) -> Faults:
        if k < k_fault:
            return Faults()
        if k_fault + 10 <= k < k_fault + 15:
            return replace(fault, wind=np.array([0.5 * (k - k_fault - 9), 0.0, 0.0]))
        return fault

    return at


def serve_toy_plant(cfg: BusConfig, name: str, runs: int = 1, cpu: int | None = None, timeout: float = 120.0) -> None:
    """Child-process entry: host the toy plant as `name` for `runs` runs, then exit."""
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    serve_plant(cfg, name, toy_factory, runs, timeout)


def fly_toy_controller(cfg: BusConfig, plant: str, request_json: bytes, timeout: float = 30.0) -> None:
    """Child-process entry: fly the toy controller against plant `plant` for one run request."""
    request = codec.decode_run_request(request_json)
    with open_session(cfg) as session:
        if not wait_for_plant(session, plant, timeout):
            raise TimeoutError(f"plant {plant!r} not found")
        ctl = ToyController(dt=request.dt)
        run = ControllerRun(session, request, ctl.inner, N_DEFAULT, outer=ctl.outer, plant=plant)
        try:
            run.start(timeout)
            run.run()
        finally:
            run.close()
