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
"""

from quadftc.control.config import Bounds, ControllerConfig, Gains, InitialEstimates, MPCConfig
from quadftc.control.controller import ControlStep, DualRateController
from quadftc.control.inner import InnerLoop, InnerSample
from quadftc.control.mixer import Mixer
from quadftc.control.mpc import LyapunovMPC, MPCProblem, MPCSolution, MPCStats
from quadftc.control.outer import OuterLoop, OuterSample
from quadftc.control.reference import Circle, FigureEight, Hover, PaperSpiral, Reference, Step, Waypoints
from quadftc.control.stability import StabilityConstants, StabilityResult, check_config, stability_conditions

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
