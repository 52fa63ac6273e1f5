"""Imported by the plant fork server alone (quadftc.engine.run_process adds it to the server's
preload): builds the paper configuration's MPC solver there, once, and opens the built-in FMU once,
so that every run process, a fork of the server, finds both done. Building the solver takes a
fresh process 0.6 s of CPU (the SQP's symbolic form, the hash of its C); opening the FMU the first
time 90 ms (fmpy's and the FMU build's modules, the compiler's identity, which runs `cc --version`).
Twenty real-time runs starting together took that CPU from the runs already flying, which then
missed steps.

Only what the cache holds already is used (the service has compiled the solver and built the FMU
for a run by the time the server starts): the server never compiles, which can take minutes. Any
failure leaves the runs to do it themselves, as they would without this module.
"""

from __future__ import annotations

import logging


def _warm() -> None:
    from quadftc.codegen import SOLVERS, is_compiled
    from quadftc.control.config import ControllerConfig
    from quadftc.control.mpc.build import build
    from quadftc.control.mpc.sqp import sqp_function

    cfg = ControllerConfig.paper()
    if cfg.mpc.solver == "fast" and cfg.mpc.codegen and is_compiled(sqp_function(cfg)):
        build(cfg, SOLVERS)


def _warm_plant() -> None:
    from quadftc.plant.build import built_model, quadrotor_spec
    from quadftc.plant.runner import FmuPlant

    path = built_model(quadrotor_spec())
    if path is not None:
        FmuPlant(path).close()


for _what, _step in (("build the MPC solver", _warm), ("open the built-in FMU", _warm_plant)):
    try:
        _step()
    except Exception:  # an exception here would end the fork server, and with it every plant process
        logging.getLogger(__name__).warning("could not %s in the fork server", _what, exc_info=True)
