"""The controller FMU and the plant FMU connected in libcosim (libcosimpy), an FMI master that is
not ours, flying paper-fault.

libcosim's fixed-step algorithm steps every FMU at once and passes outputs to inputs only after
all have stepped (Jacobi), so the plant always flies the command computed at the previous
communication point: a one-step delay quadftc's own loop does not have. The tests show that the
delay is libcosim's and the FMUs behave alike in both masters: libcosim's flight equals the same
two FMUs under fmpy in an exchange loop delayed the same way, and differs from the zero-delay run.
"""

from __future__ import annotations

import numpy as np
import pytest

libcosimpy = pytest.importorskip("libcosimpy")

from fmpy import read_model_description  # noqa: E402
from libcosimpy.CosimExecution import CosimExecution  # noqa: E402
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: E402
from libcosimpy.CosimManipulator import CosimManipulator  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402
from libcosimpy.CosimSlave import CosimLocalSlave  # noqa: E402
from tests.fmu_controller.conftest import (  # noqa: E402
    FAULT,
    FLAGS,
    RECORDED,
    ROTORS,
    START,
    STATE,
    Flight,
    fly_fmpy,
)
from tests.fmu_controller.test_controller_fmu_fmpy import flight_metrics  # noqa: E402

from quadftc.sim.presets import PAPER_FAULT_S  # noqa: E402


def fly_libcosim(plant_fmu, controller_fmu, n: int, dt: float) -> Flight:
    """paper-fault in libcosim: the FMUs connected name to name, the fault through an override
    of the plant's fault inputs at 15 s, the values observed after every step."""
    log_output_level(CosimLogLevel.ERROR)  # libcosim logs every FMI call at debug level otherwise
    pv = {v.name: v.valueReference for v in read_model_description(str(plant_fmu)).modelVariables}
    cv = {v.name: v.valueReference for v in read_model_description(str(controller_fmu)).modelVariables}
    execution = CosimExecution.from_step_size(int(round(dt * 1e9)))  # libcosim's integer nanoseconds
    plant = execution.add_local_slave(CosimLocalSlave(fmu_path=str(plant_fmu), instance_name="plant"))
    ctrl = execution.add_local_slave(CosimLocalSlave(fmu_path=str(controller_fmu), instance_name="controller"))
    override, observer = CosimManipulator.create_override(), CosimObserver.create_last_value()
    assert execution.add_manipulator(override) and execution.add_observer(observer)
    for name, value in START.items():
        assert execution.real_initial_value(plant, pv[name], value)
    assert execution.boolean_initial_value(ctrl, cv["reference_spiral"], True)
    for name in STATE:  # the measured state: plant outputs -> controller inputs (0 is success)
        assert execution.connect_real_variables(plant, pv[name], ctrl, cv[name]) == 0
    for name in ROTORS:  # the rotor commands: controller outputs -> plant inputs
        assert execution.connect_real_variables(ctrl, cv[name], plant, pv[name]) == 0
    k_fault = int(round(PAPER_FAULT_S / dt))
    xs, rs, outs = [], [], []
    for k in range(n):
        if k == k_fault:
            assert override.slave_real_values(plant, [pv[f] for f in FAULT], list(FAULT.values()))
        assert execution.step(1)
        # observed after step k: the state at k + 1 and the command the plant flies from k + 1
        xs.append(observer.last_real_values(plant, [pv[s] for s in STATE]))
        rs.append(observer.last_real_values(ctrl, [cv[r] for r in ROTORS]))
        flags = observer.last_boolean_values(ctrl, [cv[f] for f in FLAGS])
        outs.append(observer.last_real_values(ctrl, [cv[r] for r in RECORDED]) + [float(b) for b in flags])
    assert execution.status().current_time == n * int(round(dt * 1e9))
    columns = np.array(outs)
    return Flight(np.array(xs), np.array(rs), {name: columns[:, i] for i, name in enumerate(RECORDED + FLAGS)})


def test_libcosim_flies_the_fmus_as_a_delayed_exchange_loop(quadrotor_fmu, controller_fmu, run):
    cfg = run.spec.controller_config
    tel = run.telemetry
    n = len(tel.col("t"))
    lc = fly_libcosim(quadrotor_fmu, controller_fmu, n, cfg.dt)
    delayed = fly_fmpy(quadrotor_fmu, controller_fmu, n + 1, cfg.dt, delayed=True)
    # libcosim's row k is observed after step k: the delayed loop's row k + 1. Same binaries, same
    # calls in the same order: the two masters agree to rounding (1e-6 m is the equality asked of
    # the zero-delay flight; the same bound here)
    np.testing.assert_allclose(lc.x[:, 0:3], delayed.x[1:, 0:3], rtol=0, atol=1e-6)
    np.testing.assert_allclose(lc.x[:, 6:9], delayed.x[1:, 6:9], rtol=0, atol=1e-6)
    np.testing.assert_allclose(lc.rotors, delayed.rotors[1:], rtol=0, atol=1e-6)
    np.testing.assert_array_equal(lc.out["mpc_fallback"], delayed.out["mpc_fallback"][1:])

    # the delay is real: libcosim's flight is not the zero-delay run's (centimetres apart)
    gap = np.abs(lc.x[:-1, 0:3] - tel.vec("p")[1:]).max()
    assert gap > 1e-3
    # and what it costs, on the metrics of the delayed flight (rows 0..n-1 of the same loop)
    ours = flight_metrics(
        Flight(delayed.x[:n], delayed.rotors[:n], {k: v[:n] for k, v in delayed.out.items()}), tel, cfg
    )
    keys = ("rmse_m", "max_err_m", "rmse_post_fault_m", "mpc_fallbacks")
    cost = {key: (ours[key], run.metrics[key]) for key in keys}
    print(f"libcosim (one-step delay) against quadftc run: {cost}, largest position gap {gap:.4f} m")
    # the delayed loop still flies the spiral and takes the fault (it is not lost)
    assert ours["rmse_m"] < 3 * run.metrics["rmse_m"]
    assert ours["max_err_m"] < 0.5
