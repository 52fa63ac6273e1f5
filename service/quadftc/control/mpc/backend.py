"""What the MPC needs from outside pure math, handed in as one object: a cache of built solvers,
a compiler for the fast solver's CasADi function, and a way to call IPOPT safely.

`quadftc.codegen.CompiledSolvers` is the real one (C in the user cache, one build per process and
NLP, IPOPT calls serialised across the process); the sim layer hands it to every controller it
builds. `Interpreted` is the pure default: no cache, no compiler, no lock.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Any, Protocol, TypeVar

import casadi as ca

from quadftc.control.mpc.types import BuildInfo

T = TypeVar("T")


class Solvers(Protocol):
    def shared(self, key: Hashable, make: Callable[[], T]) -> T:
        """What make() builds for `key`; a backend may build it once and hand out the same object
        for the same key (everything a key covers must be all that make() depends on)."""
        ...

    def compile(self, fn: ca.Function) -> tuple[ca.Function, BuildInfo]:
        """`fn` or an equivalent compiled function (same inputs and outputs), and how it was made."""
        ...

    def call_ipopt(self, solver: ca.Function, **args: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        """One call of an IPOPT nlpsol: (its result, its stats() of exactly that call)."""
        ...


class Interpreted:
    """The pure default: every controller builds its own solver and runs it interpreted.

    IPOPT calls are not serialised: IPOPT's linear solver (MUMPS, as CasADi ships it) is not
    thread-safe, so flying several controllers with solver="ipopt" in threads of one process needs
    the process-wide backend, quadftc.codegen.CompiledSolvers (which the sim layer always uses)."""

    def shared(self, key: Hashable, make: Callable[[], T]) -> T:
        return make()

    def compile(self, fn: ca.Function) -> tuple[ca.Function, BuildInfo]:
        return fn, BuildInfo(False, "", "interpreted: no code generator handed in", 0.0)

    def call_ipopt(self, solver: ca.Function, **args: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        sol = solver(**args)
        return sol, solver.stats()
