"""The one numpy model of the quadrotor: a fixed-step RK4 of eq. (1a)/(1b), (2), (5).

Written separately from fmu/Quadrotor/model.c so the tests can check the FMU against it; the
test doubles that fly a controller without the FMU use it too, and it is the in-process
baseline of the plant benchmark. Same options as the FMU (motor lag, linear drag, full Euler
kinematics, mass rate with proportional inertia), same conventions (inputs held over a step;
lag solved exactly at the RK4 stage times; mass linear and clamped).

- ReferencePlant: the integrator, x = [p, v, q, omega]; step(cmd, dt, faults).
- ReferenceQuadrotor: the same behind FmuPlant's stepping surface (k, state(), step(rotor_cmd),
  set_faults, reset), so anything that flies an FmuPlant (the bus's plant side, a test loop)
  can fly the numpy model instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quadftc.params import INNER_PERIOD_S, QuadrotorParams
from quadftc.plant.allocation import equivalent_faults, faulty_wrench
from quadftc.plant.interface import Faults, InitialState, PlantState
from quadftc.types import FloatArray


@dataclass(frozen=True)
class ReferenceOptions:
    """Realism options, all off by default (= the paper's model). Units: h, tau_motor [s],
    drag [N s/m], m_min [kg]."""

    h: float = 1e-3
    tau_motor: float = 0.0
    drag: float = 0.0
    full_kinematics: bool = False
    m_min: float = 0.1


def r_of_q(q: FloatArray) -> FloatArray:
    """r(q) of eq. (1a): body z axis in the inertial frame (ZYX Euler angles phi, theta, psi)."""
    phi, th, psi = q
    return np.array(
        [
            np.sin(th) * np.cos(psi) * np.cos(phi) + np.sin(psi) * np.sin(phi),
            np.sin(th) * np.sin(psi) * np.cos(phi) - np.cos(psi) * np.sin(phi),
            np.cos(th) * np.cos(phi),
        ]
    )


def euler_rates(q: FloatArray, omega: FloatArray) -> FloatArray:
    """q' = W(q) omega for ZYX Euler angles (singular at theta = +-pi/2)."""
    phi, th, _ = q
    sp, cp, tt, ct = np.sin(phi), np.cos(phi), np.tan(th), np.cos(th)
    W = np.array([[1.0, sp * tt, cp * tt], [0.0, cp, -sp], [0.0, sp / ct, cp / ct]])
    return W @ omega


@dataclass
class ReferencePlant:
    """Mutable integrator state; x = [p, v, q, omega] (12,), motor (4,) [N], mass [kg]."""

    params: QuadrotorParams = field(default_factory=QuadrotorParams)
    options: ReferenceOptions = field(default_factory=ReferenceOptions)
    initial: InitialState = field(default_factory=InitialState)
    motor0: FloatArray | None = None  # initial lagged rotor thrusts [N]; default: settled at 0
    x: FloatArray = field(init=False)
    motor: FloatArray = field(init=False)
    mass: float = field(init=False)

    def __post_init__(self) -> None:
        i = self.initial
        self.x = np.concatenate([i.p, i.v, i.q, i.omega]).astype(float)
        self.motor = np.zeros(4) if self.motor0 is None else np.asarray(self.motor0, float).copy()
        self.mass = self.params.m
        self._M = self.params.allocation

    def _motor_at(self, cmd: FloatArray, s: float) -> FloatArray:
        tm = self.options.tau_motor
        return cmd if tm <= 0 else cmd + (self.motor - cmd) * np.exp(-s / tm)

    def _mass_at(self, rate: float, s: float) -> float:
        return max(self.options.m_min, self.mass + rate * s)

    def wrench(self, motor: FloatArray, faults: Faults) -> FloatArray:
        """[T, tau] [N, N m] applied for healthy rotor thrusts `motor` [N] (eq. (2), (5))."""
        return faulty_wrench(motor, faults, self._M)

    def _f(self, x: FloatArray, w: FloatArray, mass: float, faults: Faults) -> FloatArray:
        P = self.params
        v, q, om = x[3:6], x[6:9], x[9:12]
        I = P.inertia * (mass / P.m)
        force = r_of_q(q) * w[0] + np.asarray(faults.wind) - self.options.drag * v
        vdot = force / mass - np.array([0.0, 0.0, P.g])
        qdot = euler_rates(q, om) if self.options.full_kinematics else om
        omdot = (-np.cross(om, I * om) + w[1:]) / I
        return np.concatenate([v, vdot, qdot, omdot])

    def substep(self, cmd: FloatArray, faults: Faults, h: float) -> None:
        cmd = np.asarray(cmd, float)

        def k(x: FloatArray, s: float) -> FloatArray:
            return self._f(x, self.wrench(self._motor_at(cmd, s), faults), self._mass_at(faults.mass_rate, s), faults)

        x = self.x
        k1 = k(x, 0.0)
        k2 = k(x + 0.5 * h * k1, 0.5 * h)
        k3 = k(x + 0.5 * h * k2, 0.5 * h)
        k4 = k(x + h * k3, h)
        self.x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.motor = self._motor_at(cmd, h)
        self.mass = self._mass_at(faults.mass_rate, h)

    def applied_wrench(self, cmd: FloatArray, faults: Faults) -> FloatArray:
        """[T, tau] [N, N m] applied now for the held command cmd: the lagged motors, after faults."""
        return self.wrench(self._motor_at(np.asarray(cmd, float), 0.0), faults)

    def step(self, cmd: FloatArray, dt: float, faults: Faults | None = None) -> FloatArray:
        """Hold cmd over dt (a multiple of h) and return x at the end."""
        faults = Faults() if faults is None else faults
        n = int(round(dt / self.options.h))
        if abs(n * self.options.h - dt) > 1e-9 * dt:
            raise ValueError(f"dt = {dt} is not a multiple of h = {self.options.h}")
        for _ in range(n):
            self.substep(cmd, faults, self.options.h)
        return self.x


class ReferenceQuadrotor:
    """ReferencePlant stepped at a fixed dt [s] like FmuPlant: k steps done, t = k dt.

    step() holds the rotor commands T_1..T_4 [N] over dt and returns the PlantState at k + 1,
    with the wrench applied after faults and the equivalent fault parameters of eq. (5), as the
    built-in FMU reports them. options.h must divide dt (use ReferenceOptions(h=dt) for one RK4
    step per sample).
    """

    def __init__(
        self,
        dt: float = INNER_PERIOD_S,
        *,
        params: QuadrotorParams | None = None,
        initial: InitialState | None = None,
        options: ReferenceOptions | None = None,
    ):
        self.dt = float(dt)
        self.params = params if params is not None else QuadrotorParams()
        self.options = options if options is not None else ReferenceOptions()
        self._M = self.params.allocation
        self._initial = initial if initial is not None else InitialState()
        self.reset()

    @property
    def k(self) -> int:
        return self._k

    @property
    def t(self) -> float:
        return self._k * self.dt

    @property
    def faults(self) -> Faults:
        return self._faults

    def set_faults(self, faults: Faults) -> None:
        """Faults acting from the next step on (held over it, as the FMU's inputs are)."""
        self._faults = faults

    def reset(self, initial: InitialState | None = None) -> None:
        """Back to k = 0 with healthy faults and `initial` (default: the last initial state).

        Like FmuPlant, it starts with the commands at hover, so a motor lag starts settled."""
        self._initial = self._initial if initial is None else initial
        self._cmd = np.full(4, self.params.hover_thrust / 4)
        self._plant = ReferencePlant(self.params, self.options, self._initial, motor0=self._cmd)
        self._faults = Faults()
        self._k = 0

    def step(self, rotor_cmd: FloatArray) -> PlantState:
        cmd = np.asarray(rotor_cmd, dtype=float)
        if cmd.shape != (4,) or not np.all(np.isfinite(cmd)):
            raise ValueError(f"rotor_cmd must be 4 finite thrusts [N], got {rotor_cmd!r}")
        self._plant.step(cmd, self.dt, self._faults)
        self._cmd = cmd
        self._k += 1
        return self.state()

    def state(self) -> PlantState:
        """The sample at k: the state, and the wrench of the held command at the lagged motors."""
        x, f = self._plant.x, self._faults
        w = self._plant.applied_wrench(self._cmd, f)
        eq = equivalent_faults(f, self._M)
        return PlantState(
            k=self._k,
            t=self.t,
            p=x[0:3].copy(),
            v=x[3:6].copy(),
            q=x[6:9].copy(),
            omega=x[9:12].copy(),
            thrust=float(w[0]),
            torque=w[1:4].copy(),
            sigma_T=float(eq.sigma[0]),
            sigma_tau=eq.sigma[1:4].copy(),
            sigma_T0=float(eq.sigma0[0]),
            sigma_tau0=eq.sigma0[1:4].copy(),
            mass=float(self._plant.mass),
        )
