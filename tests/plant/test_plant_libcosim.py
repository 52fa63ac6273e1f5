"""Cross-check with an independent FMI master: libcosim (via libcosimpy) runs the same FMU."""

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

from quadftc.plant import mapping as sig  # noqa: E402
from quadftc.plant.interface import Faults, InitialState  # noqa: E402
from quadftc.plant.runner import FmuPlant  # noqa: E402


def test_libcosim_and_fmpy_agree(quadrotor_fmu):
    log_output_level(CosimLogLevel.ERROR)  # libcosim logs every FMI call at debug level otherwise
    md = read_model_description(str(quadrotor_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    cmds = 6.42 + 0.2 * np.random.default_rng(11).standard_normal((100, 4))
    fault = Faults(bias=np.array([1.0, 0, 0, 1.0]), sigma_T=0.9, sigma_tau=np.full(3, 0.9))

    execution = CosimExecution.from_step_size(20_000_000)  # 20 ms in libcosim's integer nanoseconds
    idx = execution.add_local_slave(CosimLocalSlave(fmu_path=str(quadrotor_fmu), instance_name="quad"))
    override = CosimManipulator.create_override()
    observer = CosimObserver.create_last_value()
    assert execution.add_manipulator(override) and execution.add_observer(observer)
    for name, value in (("p0_x", 11.0), ("p0_z", 20.0), ("v0_y", 2.0)):
        assert execution.real_initial_value(idx, vr[name], value)
    rotors = [vr[f"T{i}"] for i in range(1, 5)]
    lc = []
    for k, c in enumerate(cmds):
        if k == 50:
            assert override.slave_real_values(
                idx,
                [vr["bias_1"], vr["bias_4"], vr["sigma_T"], vr["sigma_tau_x"], vr["sigma_tau_y"], vr["sigma_tau_z"]],
                [1.0, 1.0] + [0.9] * 4,
            )
        assert override.slave_real_values(idx, rotors, list(c))
        assert execution.step(1)
        lc.append(observer.last_real_values(idx, [vr[n] for n in sig.STATE]))
    assert execution.status().current_time == 100 * 20_000_000

    initial = InitialState(p=np.array([11.0, 0.0, 20.0]), v=np.array([0.0, 2.0, 0.0]))
    with FmuPlant(quadrotor_fmu, initial=initial) as plant:
        ours = []
        for k, c in enumerate(cmds):
            if k == 50:
                plant.set_faults(fault)
            s = plant.step(c)
            ours.append(np.concatenate([s.p, s.v, s.q, s.omega]))
    # same binary, same inputs, same step sequence: libcosim's ns-based communication points snap
    # to the same 1 ms grid, so the two masters agree to rounding
    np.testing.assert_allclose(np.array(lc), np.array(ours), rtol=0, atol=1e-12)
