"""The FMI calls the plant runner makes, for FMI 2.0 and FMI 3.0 Co-Simulation FMUs alike.

FmuPlant (runner.py) speaks to an instance through one of these two classes: the same life cycle
(instantiate, initialize, set inputs, step, read outputs, reset, terminate, free), each call
mapped onto the version's own functions through FMPy's low-level bindings. Every call goes
through `check(name, function, *args)`, the runner's, which turns a status other than OK into an
FMICallError naming the call. Value-reference and Float64 buffers are ctypes arrays of c_uint and
c_double in both versions.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from pathlib import Path
from typing import Protocol

from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2False, fmi2True
from fmpy.fmi3 import (
    FMU3Slave,
    fmi3Boolean,
    fmi3False,
    fmi3Float64,
    fmi3InstanceEnvironment,
    fmi3Int32,
    fmi3IntermediateUpdateCallback,
    fmi3LogMessageCallback,
    fmi3True,
    fmi3ValueReference,
)
from fmpy.model_description import ModelDescription

from quadftc.plant.interface import FMICallError

Check = Callable[..., None]
VERSIONS = ("2.0", "3.0")  # the FMI versions the runner flies (Co-Simulation)
STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


class FmiInstance(Protocol):
    """One instance of a Co-Simulation FMU, whichever FMI version."""

    prefix: str  # "fmi2" or "fmi3": the call names in errors

    def set_real(self, vr: ctypes.Array[ctypes.c_uint], n: int, values: ctypes.Array[ctypes.c_double]) -> None: ...
    def get_real(self, vr: ctypes.Array[ctypes.c_uint], n: int, values: ctypes.Array[ctypes.c_double]) -> None: ...
    def set_integer(self, vr: int, value: int) -> None: ...
    def set_boolean(self, vr: int, value: bool) -> None: ...
    def enter_initialization(self) -> None: ...
    def exit_initialization(self) -> None: ...
    def do_step(self, t: float, dt: float) -> None: ...
    def reset(self) -> None: ...
    def terminate(self) -> None: ...
    def free(self) -> None: ...


def open_instance(
    md: ModelDescription,
    unzipdir: str,
    instance_name: str,
    env: int,
    check: Check,
    log2: object,
    log3: object,
    add_proxy: Callable[[fmi2CallbackFunctions], None],
) -> FmiInstance:
    """Load and instantiate the FMU (its version's way); `env` tags its log messages."""
    if md.fmiVersion == "3.0":
        return Fmi3(md, unzipdir, instance_name, env, check, log3)
    return Fmi2(md, unzipdir, instance_name, env, check, log2, add_proxy)


class Fmi2:
    prefix = "fmi2"

    def __init__(
        self,
        md: ModelDescription,
        unzipdir: str,
        instance_name: str,
        env: int,
        check: Check,
        logger: object,
        add_proxy: Callable[[fmi2CallbackFunctions], None],
    ):
        self.check = check
        self.fmu = FMU2Slave(
            guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )  # fmt: skip
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = logger
        self.callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self.callbacks.freeMemory = defaultCallbacks.freeMemory
        self.callbacks.componentEnvironment = env
        add_proxy(self.callbacks)
        self.c = self.fmu.fmi2Instantiate(
            instance_name.encode(),
            1,
            md.guid.encode(),
            Path(unzipdir, "resources").as_uri().encode(),
            ctypes.byref(self.callbacks),
            fmi2False,
            fmi2False,
        )
        if not self.c:  # fmi2Instantiate has no status: NULL is its failure
            self.fmu.freeLibrary()
            raise FMICallError("fmi2Instantiate", "NULL", "")
        self.fmu.component = self.c

    def set_real(self, vr: ctypes.Array[ctypes.c_uint], n: int, values: ctypes.Array[ctypes.c_double]) -> None:
        self.check("fmi2SetReal", self.fmu.fmi2SetReal, self.c, vr, n, values)

    def get_real(self, vr: ctypes.Array[ctypes.c_uint], n: int, values: ctypes.Array[ctypes.c_double]) -> None:
        self.check("fmi2GetReal", self.fmu.fmi2GetReal, self.c, vr, n, values)

    def set_integer(self, vr: int, value: int) -> None:
        self.check(
            "fmi2SetInteger", self.fmu.fmi2SetInteger, self.c, (ctypes.c_uint * 1)(vr), 1, (ctypes.c_int * 1)(value)
        )

    def set_boolean(self, vr: int, value: bool) -> None:
        flag = (ctypes.c_int * 1)(fmi2True if value else fmi2False)
        self.check("fmi2SetBoolean", self.fmu.fmi2SetBoolean, self.c, (ctypes.c_uint * 1)(vr), 1, flag)

    def enter_initialization(self) -> None:
        self.check("fmi2SetupExperiment", self.fmu.fmi2SetupExperiment, self.c, fmi2False, 0.0, 0.0, fmi2False, 0.0)
        self.check("fmi2EnterInitializationMode", self.fmu.fmi2EnterInitializationMode, self.c)

    def exit_initialization(self) -> None:
        self.check("fmi2ExitInitializationMode", self.fmu.fmi2ExitInitializationMode, self.c)

    def do_step(self, t: float, dt: float) -> None:
        self.check("fmi2DoStep", self.fmu.fmi2DoStep, self.c, t, dt, fmi2True)

    def reset(self) -> None:
        self.check("fmi2Reset", self.fmu.fmi2Reset, self.c)

    def terminate(self) -> None:
        self.check("fmi2Terminate", self.fmu.fmi2Terminate, self.c)

    def free(self) -> None:
        self.fmu.fmi2FreeInstance(self.c)
        self.fmu.freeLibrary()


class Fmi3:
    prefix = "fmi3"

    def __init__(self, md: ModelDescription, unzipdir: str, instance_name: str, env: int, check: Check, logger: object):
        self.check = check
        self.fmu = FMU3Slave(
            guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )  # fmt: skip
        self.logger = logger
        self.no_update = fmi3IntermediateUpdateCallback()  # NULL: no intermediate updates asked for
        self.c = self.fmu.fmi3InstantiateCoSimulation(
            instance_name.encode(),
            md.guid.encode(),  # fmpy reads FMI 3.0's instantiationToken into guid
            (str(Path(unzipdir, "resources")) + "/").encode(),
            fmi3False,
            fmi3False,
            fmi3False,  # eventModeUsed
            fmi3False,  # earlyReturnAllowed
            (fmi3ValueReference * 0)(),
            0,
            fmi3InstanceEnvironment(env),
            logger,
            self.no_update,
        )
        if not self.c:  # no status either: NULL is its failure
            self.fmu.freeLibrary()
            raise FMICallError("fmi3InstantiateCoSimulation", "NULL", "")
        self.fmu.component = self.c
        self.flags = [fmi3Boolean() for _ in range(3)]
        self.last_time = fmi3Float64()

    def set_real(self, vr: ctypes.Array[ctypes.c_uint], n: int, values: ctypes.Array[ctypes.c_double]) -> None:
        self.check("fmi3SetFloat64", self.fmu.fmi3SetFloat64, self.c, vr, n, values, n)

    def get_real(self, vr: ctypes.Array[ctypes.c_uint], n: int, values: ctypes.Array[ctypes.c_double]) -> None:
        self.check("fmi3GetFloat64", self.fmu.fmi3GetFloat64, self.c, vr, n, values, n)

    def set_integer(self, vr: int, value: int) -> None:
        self.check(
            "fmi3SetInt32", self.fmu.fmi3SetInt32, self.c, (fmi3ValueReference * 1)(vr), 1, (fmi3Int32 * 1)(value), 1
        )

    def set_boolean(self, vr: int, value: bool) -> None:
        flag = (fmi3Boolean * 1)(bool(value))
        self.check("fmi3SetBoolean", self.fmu.fmi3SetBoolean, self.c, (fmi3ValueReference * 1)(vr), 1, flag, 1)

    def enter_initialization(self) -> None:
        self.check(
            "fmi3EnterInitializationMode",
            self.fmu.fmi3EnterInitializationMode,
            self.c,
            fmi3False,
            0.0,
            0.0,
            fmi3False,
            0.0,
        )

    def exit_initialization(self) -> None:
        self.check("fmi3ExitInitializationMode", self.fmu.fmi3ExitInitializationMode, self.c)

    def do_step(self, t: float, dt: float) -> None:
        event, terminate, early = (ctypes.byref(f) for f in self.flags)
        self.check(
            "fmi3DoStep", self.fmu.fmi3DoStep, self.c, t, dt, fmi3True, event, terminate, early,
            ctypes.byref(self.last_time),
        )  # fmt: skip

    def reset(self) -> None:
        self.check("fmi3Reset", self.fmu.fmi3Reset, self.c)

    def terminate(self) -> None:
        self.check("fmi3Terminate", self.fmu.fmi3Terminate, self.c)

    def free(self) -> None:
        self.fmu.fmi3FreeInstance(self.c)
        self.fmu.freeLibrary()


def log3_callback(on_log: Callable[[int | None, bytes | None, int, bytes | None, bytes | None], None]) -> object:
    """An FMI 3.0 log callback that hands messages to the runner's FMI 2.0-shaped handler (the
    instance environment is the plant's id; FMI 3.0 passes no instance name)."""

    def log(env: int | None, status: int, category: bytes | None, message: bytes | None) -> None:
        on_log(env, b"", status, category, message)

    return fmi3LogMessageCallback(log)


__all__ = ["VERSIONS", "FmiInstance", "fmi2CallbackLoggerTYPE", "log3_callback", "open_instance"]
