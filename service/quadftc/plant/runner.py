"""FmuPlant: fly any FMI 2.0 or FMI 3.0 Co-Simulation FMU through the plant interface, at FMPy's
low level (the calls of each version: quadftc/plant/fmi_api.py; this docstring names FMI 2.0's).

One instance = one FMU instance: instantiate, setupExperiment,
enter/exit initialization, then one fmi2DoStep(k*dt, dt) per step() with the rotor command held.
Value references are resolved once by name (quadftc/plant/mapping.py); step() does one
fmi2SetReal for the commands, one fmi2DoStep and one fmi2GetReal for all outputs, through
preallocated buffers.

Actuator-side fault injection (for FMUs without native fault inputs; see Faults for the order):
  * rotor effectiveness and bias: applied by the runner to the rotor commands
    (rotor_i = eff_i T_i + bias_i; an FMU that takes rotor thrusts then applies M itself);
  * wrench-level sigma_T, sigma_tau, sigma_T0, sigma_tau0: applied by the runner through
    M = params.allocation: to the wrench when the FMU takes one; when it takes rotor thrusts,
    the rotors are commanded M^-1 (the faulty wrench of M times the commands), i.e.
    rotor = M^-1 (diag(sigma) M (eff T_cmd) + sigma0) + bias, which gives the FMU (whose rotors
    must be laid out as M says) the wrench of eq. (5). Without wrench faults the rotors get
    eff T_cmd + bias as before, with no round trip through M;
  * if the FMU has native wrench-fault inputs but no rotor-fault inputs, the runner scales the
    rotor commands by eff and folds M bias into the native sigma0 inputs (keeps the exact order);
  * wind and mass_rate need native inputs; non-zero values are refused otherwise.
When the FMU lacks the equivalent-fault outputs, PlantState.sigma_* are computed from the
injected Faults with params.allocation; the applied wrench is reported when the runner computed
it (wrench FMU, all wrench faults runner-side), NaN when unknown.

Every FMI call that does not return fmi2OK raises FMICallError naming the call and the status;
a failure after construction also closes the plant (instance freed, files removed), after which
every call raises PlantError. The caller keeps the samples it already has.
"""

from __future__ import annotations

import ctypes
import logging
import math
import shutil
from collections import deque
from collections.abc import Callable
from dataclasses import replace
from itertools import count
from pathlib import Path
from typing import NoReturn

import numpy as np
import numpy.typing as npt
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2Real, fmi2ValueReference
from fmpy.model_description import ModelDescription

from quadftc.params import INNER_PERIOD_S, QuadrotorParams
from quadftc.plant import mapping as sig
from quadftc.plant.allocation import equivalent_faults, sigma0_vector, sigma_vector
from quadftc.plant.fmi_api import STATUS_NAMES, VERSIONS, FmiInstance, log3_callback, open_instance
from quadftc.plant.interface import Faults, FMICallError, InitialState, MappingError, PlantError, PlantState
from quadftc.plant.mapping import Binding, Bound, Mapping, bind
from quadftc.types import FloatArray

_log = logging.getLogger(__name__)
_PARAMETER_TYPES = ("Real", "Float64", "Integer", "Int32", "Boolean")  # FMI 2.0 and 3.0 names
_LEVEL = (logging.DEBUG, logging.WARNING, logging.WARNING, logging.ERROR, logging.CRITICAL, logging.INFO)

# FMPy's native proxy (which formats the FMU's printf-style messages) keeps ONE global Python
# callback, so every plant installs the same one and messages are routed by componentEnvironment,
# an integer id per plant.
_LOG_BUFFERS: dict[int, deque[str]] = {}
_ids = count(1)


def _on_fmu_log(
    env: int | None, instance_name: bytes | None, status: int, category: bytes | None, message: bytes | None
) -> None:
    label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else f"status {status}"
    text = (message or b"").decode("utf-8", "replace")
    name = (instance_name or b"").decode("utf-8", "replace")
    buf = _LOG_BUFFERS.get(env or 0)
    if buf is not None:
        buf.append(f"[{label}] {text}")
    _log.log(_LEVEL[status] if 0 <= status < len(_LEVEL) else logging.ERROR, "%s: [%s] %s", name, label, text)


_LOGGER = fmi2CallbackLoggerTYPE(_on_fmu_log)
_LOGGER3 = log3_callback(_on_fmu_log)  # FMI 3.0's, routed the same way (by the instance environment)


def _add_logger_proxy(callbacks: fmi2CallbackFunctions) -> None:
    try:
        from fmpy.logging import addLoggerProxy
    except Exception as e:  # the proxy is a native helper; without it messages stay unformatted
        _log.warning("FMPy logger proxy unavailable (%s); FMU messages may be unformatted", e)
        return
    addLoggerProxy(ctypes.byref(callbacks))


def _to_fmu(values: FloatArray, scale: FloatArray, offset: FloatArray) -> FloatArray:
    return (values - offset) / scale


def _default_fmu() -> Path:
    from quadftc.plant.build import default_fmu  # the build is needed only when no FMU is given

    return default_fmu()


def _read_model_description(fmu_path: Path) -> ModelDescription:
    """The FMU's model description; FMI 2.0 and 3.0 Co-Simulation FMUs are flown."""
    try:
        md = read_model_description(str(fmu_path))
    except Exception as e:  # fmpy raises plain Exceptions for unreadable archives and XML
        raise PlantError(f"cannot read FMU {fmu_path}: {e}") from e
    if md.fmiVersion not in VERSIONS or md.coSimulation is None:
        raise PlantError(
            f"FMU {fmu_path}: need FMI 2.0 or 3.0 Co-Simulation, got FMI {md.fmiVersion}"
            f"{'' if md.coSimulation else ' without Co-Simulation'}"
        )
    return md


def vehicle_parameters(
    fmu_path: str | Path, mapping: str | Path | Mapping | None = None
) -> tuple[dict[str, float], dict[str, float]]:
    """The Table 1 parameters an FMU under `mapping` flies, in standard units: (its mapped
    parameters' start values, the values the mapping sets into it). PlantError or MappingError
    as when the FMU is loaded."""
    md, binding = bound(fmu_path, mapping)
    return sig.parameter_values(md, binding), dict(binding.stated)


def bound(fmu_path: str | Path, mapping: str | Path | Mapping | None = None) -> tuple[ModelDescription, Binding]:
    """An FMU's model description and what it offers under `mapping`, without loading it.
    PlantError or MappingError as when the FMU is loaded."""
    md = _read_model_description(Path(fmu_path))
    return md, bind(md, _as_mapping(mapping))


def _as_mapping(mapping: str | Path | Mapping | None) -> Mapping:
    """None is the identity; a path is a mapping file."""
    if mapping is None:
        return Mapping.identity_mapping()
    if isinstance(mapping, Mapping):
        return mapping
    return Mapping.load(mapping)


class FmuPlant:
    """A plant stepped at a fixed dt [s]; k steps done, t = k*dt. See the module docstring."""

    def __init__(
        self,
        fmu_path: str | Path | None = None,
        *,
        mapping: str | Path | Mapping | None = None,
        dt: float = INNER_PERIOD_S,
        params: QuadrotorParams | None = None,
        initial: InitialState | None = None,
        fmu_parameters: dict[str, float] | None = None,
        instance_name: str = "plant",
    ):
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        self.dt = float(dt)
        initial = initial if initial is not None else InitialState()
        self.k = 0
        self.params = params if params is not None else QuadrotorParams()
        self._M = self.params.allocation
        self._closed = False
        self.failure: PlantError | None = None
        self._fmu: FmiInstance | None = None
        self._unzipdir: str | None = None
        self._env = next(_ids)
        self._log_buffer: deque[str] = deque(maxlen=20)

        self.fmu_path = Path(fmu_path) if fmu_path is not None else _default_fmu()
        md = _read_model_description(self.fmu_path)
        self.model_description = md
        self.binding: Binding = bind(md, _as_mapping(mapping))
        self._set_params = params is not None
        if params is None and self.binding.stated:  # the mapping's vehicle: the runner's M and hover fit it
            self.params = replace(self.params, **dict(self.binding.stated))
            self._M = self.params.allocation
        self._check_parameters()
        self._raw_params = self._resolve_fmu_parameters(fmu_parameters or {})
        self._check_initial(initial)
        self._initial = initial
        self._prepare_buffers()
        self._faults = Faults()
        self._open(initial, instance_name)

    # ------------------------------------------------------------------ loading

    def _open(self, initial: InitialState, instance_name: str) -> None:
        """Instantiate and initialize the FMU; on any failure free what was made, then raise a
        PlantError (or the interrupt as is)."""
        try:
            self._instantiate(instance_name)
            self._start(initial)
        except BaseException as e:
            self._release()
            if isinstance(e, PlantError):
                raise
            if isinstance(e, Exception):
                raise PlantError(f"cannot load FMU {self.fmu_path}: {e}") from e
            raise

    def _instantiate(self, instance_name: str) -> None:
        """Load and instantiate the FMU; its messages go to this plant's buffer, tagged by its id."""
        self._unzipdir = extract(str(self.fmu_path))
        _LOG_BUFFERS[self._env] = self._log_buffer
        try:
            self._fmu = open_instance(
                self.model_description,
                self._unzipdir,
                instance_name,
                self._env,
                self._call,
                _LOGGER,
                _LOGGER3,
                _add_logger_proxy,
            )
        except FMICallError as e:  # instantiation has no status: NULL is its failure
            raise FMICallError(e.call, e.status, self._log_detail()) from None

    # ------------------------------------------------------------------ set-up helpers

    def _check_parameters(self) -> None:
        """Explicit params must reach the FMU, except l of a wrench FMU (then only the runner's M uses it)."""
        if not self._set_params:
            return
        missing = [
            name
            for name, b in zip(sig.PARAMETERS, self.binding.parameters)
            if b is None and not (name == "l" and self.binding.mode == "wrench")
        ]
        if missing:
            raise MappingError(
                f"FMU {self.binding.fmu!r} (mapping: {self.binding.mapping}) cannot take the "
                f"parameters {', '.join(missing)}; pass params=None to keep the FMU's own values"
            )

    def _resolve_fmu_parameters(self, values: dict[str, float]) -> list[tuple[str, int, float]]:
        by_name = {v.name: v for v in self.model_description.modelVariables}
        out: list[tuple[str, int, float]] = []
        problems: list[str] = []
        for name, value in values.items():
            var = by_name.get(name)
            if var is None:
                problems.append(f"{name!r}: no such variable")
            elif var.causality not in ("parameter", "input") or var.type not in _PARAMETER_TYPES:
                problems.append(f"{name!r}: is a {var.causality} {var.type}, needs a Real/Integer/Boolean parameter")
            else:
                out.append((var.type, var.valueReference, value))
        if problems:
            raise MappingError(f"fmu_parameters for FMU {self.binding.fmu!r}: " + "; ".join(problems))
        return out

    def _check_initial(self, initial: InitialState) -> None:
        values = np.concatenate([initial.p, initial.v, initial.q, initial.omega]).astype(float)
        if values.shape != (12,) or not np.all(np.isfinite(values)):
            raise ValueError("InitialState needs finite p, v, q, omega of shape (3,) each")
        missing = [s for s, b, x in zip(sig.INITIAL_STATE, self.binding.initial, values) if b is None and x != 0.0]
        if missing:
            raise MappingError(
                f"FMU {self.binding.fmu!r} (mapping: {self.binding.mapping}) has no initial-state "
                f"parameters {', '.join(missing)} for the non-zero initial state asked for"
            )

    def _prepare_buffers(self) -> None:
        b = self.binding

        def arrays(group: tuple[Bound, ...]) -> tuple[ctypes.Array[ctypes.c_uint], FloatArray, FloatArray]:
            vr = (fmi2ValueReference * len(group))(*[x.vr for x in group])
            return vr, np.array([x.scale for x in group]), np.array([x.offset for x in group])

        self._cmd_vr, self._cmd_scale, self._cmd_offset = arrays(b.commands)
        self._cmd_buf = (fmi2Real * len(b.commands))()
        self._cmd_np = np.ctypeslib.as_array(self._cmd_buf)
        outputs = list(b.state)
        self._i_wrench = self._i_eq = self._i_mass = -1
        for attr, group in (("_i_wrench", b.applied_wrench), ("_i_eq", b.equivalent_faults), ("_i_mass", b.mass)):
            if group is not None:
                setattr(self, attr, len(outputs))
                outputs += group
        self._out_vr, self._out_scale, self._out_offset = arrays(tuple(outputs))
        self._out_buf = (fmi2Real * len(outputs))()
        self._out_np = np.ctypeslib.as_array(self._out_buf)
        self._n_out = len(outputs)
        # faults applied by the runner (updated by set_faults)
        self._eff = np.ones(4)
        self._bias = np.zeros(4)
        self._sigma = np.ones(4)
        self._add = np.zeros(4)  # M bias + sigma0 when the runner forms the wrench
        self._sigma0 = np.zeros(4)
        self._through_M = False
        self._eq = equivalent_faults(Faults(), self._M)
        self._runner_wrench = b.mode == "wrench" and b.wrench_faults is None
        self._last_wrench = np.full(4, np.nan)

    def _call(self, name: str, fn: Callable[..., int], *args: object) -> None:
        try:
            status = fn(*args)
        except FMICallException as e:  # fmpy raises for statuses above fmi2Warning
            status = e.status
        if status != 0:
            known = 0 <= status < len(STATUS_NAMES)
            label = f"{name[:4]}{STATUS_NAMES[status]}" if known else f"status {status}"  # e.g. fmi2Error
            raise FMICallError(name, label, self._log_detail())

    def _log_detail(self, prefix: str = "") -> str:
        return (prefix + " | ".join(self._log_buffer)) if self._log_buffer else ""

    def _set(self, group: tuple[Bound, ...], values: npt.ArrayLike) -> None:
        raw = _to_fmu(
            np.asarray(values, float), np.array([x.scale for x in group]), np.array([x.offset for x in group])
        )
        vr = (fmi2ValueReference * len(group))(*[x.vr for x in group])
        self._require_open().set_real(vr, len(group), (fmi2Real * len(group))(*raw))

    def _start(self, initial: InitialState) -> None:
        fmu, b = self._require_open(), self.binding
        # explicit params set every parameter the FMU takes; otherwise only the mapping's values
        names = set(sig.PARAMETERS) if self._set_params else {name for name, _ in b.stated}
        if names:
            P = self.params
            pairs = [
                (bd, getattr(P, name))
                for name, bd in zip(sig.PARAMETERS, b.parameters)
                if bd is not None and name in names
            ]
            if pairs:
                self._set(tuple(p for p, _ in pairs), [v for _, v in pairs])
        for typ, vr, value in self._raw_params:
            if typ in sig.REAL_TYPES:
                fmu.set_real((fmi2ValueReference * 1)(vr), 1, (fmi2Real * 1)(float(value)))
            elif typ in ("Integer", "Int32"):
                fmu.set_integer(vr, int(value))
            else:
                fmu.set_boolean(vr, bool(value))
        x0 = np.concatenate([initial.p, initial.v, initial.q, initial.omega]).astype(float)
        pairs = [(bd, x) for bd, x in zip(b.initial, x0) if bd is not None]
        if pairs:
            self._set(tuple(p for p, _ in pairs), [x for _, x in pairs])
        fmu.enter_initialization()
        # commands at hover while initializing, so a motor lag starts settled in hover
        mg = self.params.hover_thrust
        self._cmd_np[:] = _to_fmu(
            np.full(4, mg / 4) if b.mode == "rotor" else np.array([mg, 0.0, 0.0, 0.0]),
            self._cmd_scale,
            self._cmd_offset,
        )
        fmu.set_real(self._cmd_vr, 4, self._cmd_buf)
        self._apply_faults(Faults())
        fmu.exit_initialization()
        self.k = 0
        self._last_wrench = np.full(4, np.nan)
        self._state = self._read_state(fmu)

    # ------------------------------------------------------------------ faults

    def _apply_faults(self, f: Faults) -> None:
        b = self.binding
        eff = np.asarray(f.effectiveness, float)
        bias = np.asarray(f.bias, float)
        sigma, sigma0 = sigma_vector(f), sigma0_vector(f)
        wind = np.asarray(f.wind, float)
        shapes = (eff.shape, bias.shape, sigma.shape, sigma0.shape, wind.shape)
        if shapes != ((4,), (4,), (4,), (4,), (3,)):
            raise ValueError(f"Faults arrays have the wrong shapes {shapes}")
        if not all(np.all(np.isfinite(a)) for a in (eff, bias, sigma, sigma0, wind)) or not math.isfinite(f.mass_rate):
            raise ValueError("Faults must be finite")
        unsupported = []
        if b.wind is None and np.any(wind != 0.0):
            unsupported.append("wind (no wind inputs)")
        if b.mass_rate is None and f.mass_rate != 0.0:
            unsupported.append("mass_rate (no mass rate input)")
        if unsupported:
            raise PlantError(f"FMU {b.fmu!r} cannot take these faults: {'; '.join(unsupported)}")

        # what the FMU does natively, the runner leaves neutral, and vice versa
        run_eff, run_bias = (np.ones(4), np.zeros(4)) if b.rotor_faults is not None else (eff, bias)
        if b.rotor_faults is not None:
            self._set(b.rotor_faults, np.concatenate([eff, bias]))
        if b.wrench_faults is not None:
            native_sigma0 = sigma0 + self._M @ run_bias  # fold the runner's bias in: keeps the order exact
            run_bias = np.zeros(4)
            self._set(b.wrench_faults, np.concatenate([sigma, native_sigma0]))
            run_sigma, run_sigma0 = np.ones(4), np.zeros(4)
        else:
            run_sigma, run_sigma0 = sigma, sigma0
        if b.wind is not None:
            self._set(b.wind, wind)
        if b.mass_rate is not None:
            self._set(b.mass_rate, [f.mass_rate])
        self._eff, self._bias, self._sigma = run_eff, run_bias, run_sigma
        self._add = self._M @ run_bias + run_sigma0
        self._sigma0 = run_sigma0
        self._through_M = b.mode == "rotor" and bool(np.any(run_sigma != 1.0) or np.any(run_sigma0 != 0.0))
        self._eq = equivalent_faults(f, self._M)
        self._faults = f

    def set_faults(self, faults: Faults) -> None:
        """Faults and disturbances from the next step on (see the module docstring for who applies them)."""
        self._require_open()
        try:
            self._apply_faults(faults)
        except FMICallError as e:
            self._fail(e)

    @property
    def faults(self) -> Faults:
        return self._faults

    # ------------------------------------------------------------------ stepping

    def _read_state(self, fmu: FmiInstance) -> PlantState:
        fmu.get_real(self._out_vr, self._n_out, self._out_buf)
        y = self._out_np * self._out_scale + self._out_offset
        if self._i_wrench >= 0:
            w = y[self._i_wrench : self._i_wrench + 4]
        else:
            w = self._last_wrench
        eq = y[self._i_eq : self._i_eq + 8] if self._i_eq >= 0 else np.concatenate([self._eq.sigma, self._eq.sigma0])
        return PlantState(
            k=self.k,
            t=self.k * self.dt,
            p=y[0:3],
            v=y[3:6],
            q=y[6:9],
            omega=y[9:12],
            thrust=float(w[0]),
            torque=np.array(w[1:4]),
            sigma_T=float(eq[0]),
            sigma_tau=np.array(eq[1:4]),
            sigma_T0=float(eq[4]),
            sigma_tau0=np.array(eq[5:8]),
            mass=float(y[self._i_mass]) if self._i_mass >= 0 else float("nan"),
        )

    def step(self, rotor_cmd: FloatArray) -> PlantState:
        """Hold rotor_cmd (T_1..T_4 [N], shape (4,)) over dt with one doStep; return the state at k+1."""
        fmu = self._require_open()
        cmd = np.asarray(rotor_cmd, dtype=float)
        if cmd.shape != (4,) or not np.all(np.isfinite(cmd)):
            raise ValueError(f"rotor_cmd must be 4 finite thrusts [N], got {rotor_cmd!r}")
        if self._through_M:  # rotor thrusts that make the faulty wrench (see the module docstring)
            u = np.linalg.solve(self._M, self._sigma * (self._M @ (self._eff * cmd)) + self._sigma0) + self._bias
        elif self.binding.mode == "rotor":
            u = self._eff * cmd + self._bias
        else:
            u = self._sigma * (self._M @ (self._eff * cmd)) + self._add
            if self._runner_wrench:
                self._last_wrench = u
        self._cmd_np[:] = (u - self._cmd_offset) / self._cmd_scale
        try:
            fmu.set_real(self._cmd_vr, 4, self._cmd_buf)
            # communication point from the integer step count, never accumulated
            fmu.do_step(self.k * self.dt, self.dt)
            self.k += 1
            self._state = self._read_state(fmu)
        except FMICallError as e:
            self._fail(e)
        return self._state

    def state(self) -> PlantState:
        """The current sample (at k)."""
        self._require_open()
        return self._state

    @property
    def t(self) -> float:
        return self.k * self.dt

    def reset(self, initial: InitialState | None = None) -> None:
        """Back to k = 0 with healthy faults and `initial` (default: the last initial state)."""
        fmu = self._require_open()
        initial = self._initial if initial is None else initial
        self._check_initial(initial)
        try:
            fmu.reset()
            self._start(initial)
        except FMICallError as e:
            self._fail(e)
        self._initial = initial

    # ------------------------------------------------------------------ life cycle

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def log(self) -> tuple[str, ...]:
        """The FMU's most recent log messages."""
        return tuple(self._log_buffer)

    def _require_open(self) -> FmiInstance:
        """The FMU instance (there from its loading in __init__ until _release); a PlantError once closed."""
        if self._closed or self._fmu is None:
            why = f": {self.failure}" if self.failure is not None else ""
            raise PlantError(f"plant {self.fmu_path.name} is closed{why}")
        return self._fmu

    def _fail(self, error: FMICallError) -> NoReturn:
        """End the run cleanly: free the instance (no further FMI calls on a failed one), then raise."""
        self.failure = error
        self._release()
        raise error

    def _release(self) -> None:
        self._closed = True
        fmu, self._fmu = self._fmu, None
        if fmu is not None:
            fmu.free()
        _LOG_BUFFERS.pop(self._env, None)
        if self._unzipdir is not None:
            shutil.rmtree(self._unzipdir, ignore_errors=True)
            self._unzipdir = None

    def close(self) -> None:
        """Terminate and free the FMU; safe to call twice or after a failure."""
        if self._closed:
            return
        if self._fmu is None:  # construction failed before the FMU was loaded
            self._release()
            return
        try:
            self._fmu.terminate()
        except FMICallError as e:  # still free everything; the failure is reported, not swallowed
            _log.warning("closing %s: %s", self.fmu_path.name, e)
        finally:
            self._release()

    def __enter__(self) -> FmuPlant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        if not getattr(self, "_closed", True):
            self.close()
