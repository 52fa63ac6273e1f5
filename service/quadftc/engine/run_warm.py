"""Imported by the plant fork server alone (quadftc.engine.run_process adds it to the server's
preload): builds the paper configuration's MPC solver there, once, so that every run process, a
fork of the server, finds it built. Building it takes a fresh process 0.6 s of CPU (the SQP's
symbolic form, the hash of its C), and twenty real-time runs starting together took that CPU from
the runs already flying, which then missed steps.

Only a solver whose library the cache holds already is built (the service has compiled it for a
run by the time the server starts): the server never compiles, which can take minutes. Any
failure leaves the runs to build their solver themselves, as they would without this module.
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


try:
    _warm()
except Exception:  # an exception here would end the fork server, and with it every plant process
    logging.getLogger(__name__).warning("could not build the MPC solver in the fork server", exc_info=True)
