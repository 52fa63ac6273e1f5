"""The controller of Xu, Suleman & Shi (2023) as pure math: no I/O, no transport, no plant.

- `config`     one typed configuration (Table 1, Section 6 gains, the CHOICEs of docs/paper-notes.md)
- `reference`  desired trajectories with analytic derivatives
- `mpc`        the Lyapunov-based MPC (18) with its Lemma-1 solution (21); what it needs from
               outside pure math (a compiler, caches, a lock) is handed in (`mpc.Solvers`)
- `outer`      the outer loop every N Delta: (10), (12), (17), (18)
- `inner`      the inner loop every Delta: (28), (29), (27) and the mixer
- `controller` the dual-rate composition, scheduled by the integer step k
- `pid`        the cascaded PID baseline (no fault knowledge), composed the same way
- `stability`  the conditions (C1), (C2) of Theorem 1

The names below load on first use (PEP 562): the MPC brings CasADi, which costs a process nearly
half a second of CPU to import, and a process that needs one light part (the configuration, a
plant process's vehicle) should not pay for it.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from quadftc.control.config import Bounds, ControllerConfig, Gains, InitialEstimates, MPCConfig
    from quadftc.control.controller import ControlStep, DualRateController
    from quadftc.control.inner import InnerLoop, InnerSample
    from quadftc.control.mixer import Mixer
    from quadftc.control.mpc import LyapunovMPC, MPCProblem, MPCSolution, MPCStats
    from quadftc.control.outer import OuterLoop, OuterSample
    from quadftc.control.reference import Circle, FigureEight, Hover, PaperSpiral, Reference, Step, Waypoints
    from quadftc.control.stability import StabilityConstants, StabilityResult, check_config, stability_conditions

_HOME = {
    "Bounds": "quadftc.control.config",
    "ControllerConfig": "quadftc.control.config",
    "Gains": "quadftc.control.config",
    "InitialEstimates": "quadftc.control.config",
    "MPCConfig": "quadftc.control.config",
    "ControlStep": "quadftc.control.controller",
    "DualRateController": "quadftc.control.controller",
    "InnerLoop": "quadftc.control.inner",
    "InnerSample": "quadftc.control.inner",
    "Mixer": "quadftc.control.mixer",
    "LyapunovMPC": "quadftc.control.mpc",
    "MPCProblem": "quadftc.control.mpc",
    "MPCSolution": "quadftc.control.mpc",
    "MPCStats": "quadftc.control.mpc",
    "OuterLoop": "quadftc.control.outer",
    "OuterSample": "quadftc.control.outer",
    "Circle": "quadftc.control.reference",
    "FigureEight": "quadftc.control.reference",
    "Hover": "quadftc.control.reference",
    "PaperSpiral": "quadftc.control.reference",
    "Reference": "quadftc.control.reference",
    "Step": "quadftc.control.reference",
    "Waypoints": "quadftc.control.reference",
    "StabilityConstants": "quadftc.control.stability",
    "StabilityResult": "quadftc.control.stability",
    "check_config": "quadftc.control.stability",
    "stability_conditions": "quadftc.control.stability",
}


def __getattr__(name: str) -> Any:
    """A name of __all__ from its module, or a submodule, imported when first asked for."""
    home = _HOME.get(name)
    if home is not None:
        value = getattr(importlib.import_module(home), name)
    else:
        try:
            value = importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError:
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    globals()[name] = value
    return value


__all__ = [
    "Bounds",
    "Circle",
    "ControlStep",
    "ControllerConfig",
    "DualRateController",
    "FigureEight",
    "Gains",
    "Hover",
    "InitialEstimates",
    "InnerLoop",
    "InnerSample",
    "LyapunovMPC",
    "MPCConfig",
    "MPCProblem",
    "MPCSolution",
    "MPCStats",
    "Mixer",
    "OuterLoop",
    "OuterSample",
    "PaperSpiral",
    "Reference",
    "StabilityConstants",
    "StabilityResult",
    "Step",
    "Waypoints",
    "check_config",
    "stability_conditions",
]
