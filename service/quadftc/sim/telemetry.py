"""The telemetry table: one row per inner step, flat named float columns.

Column names are a contract (CSV header, REST JSON keys, the dashboard): extend, never rename.
Vector quantities get axis suffixes (_x/_y/_z, _1.._4 for rotors).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from quadftc.types import FloatArray

_XYZ = ("x", "y", "z")


def _vec(name: str, n: int = 3) -> list[str]:
    suffix = _XYZ if n == 3 else tuple(str(i) for i in range(1, n + 1))
    return [f"{name}_{s}" for s in suffix]


# The columns, in order, by quantity: (name, components, unit, meaning). A vector quantity of n
# components gives the columns name_x.._z (n = 3) or name_1.._4 (n = 4). COLUMNS and the data
# dictionary (COLUMN_INFO, GET /api/telemetry/columns, docs/telemetry.md) both come from here.
QUANTITIES: tuple[tuple[str, int, str, str], ...] = (
    ("k", 1, "1", "inner step index"),
    ("t", 1, "s", "simulation time k Δ"),
    ("p", 3, "m", "position, inertial frame (z up)"),
    ("pd", 3, "m", "reference position p_d(t)"),
    ("v", 3, "m/s", "velocity, inertial frame"),
    ("vd", 3, "m/s", "reference velocity"),
    ("q", 3, "rad", "attitude (x: roll φ, y: pitch θ, z: yaw ψ)"),
    ("qr", 3, "rad", "attitude command q^r of the outer loop"),
    ("omega", 3, "rad/s", "body angular rate"),
    ("err", 1, "m", "position error ‖p − p_d‖"),
    ("uT", 1, "N", "thrust command u_T of the outer loop (MPC)"),
    ("u_tau", 3, "N.m", "torque command u_τ of the inner loop"),
    ("rotor", 4, "N", "rotor thrust commands T_1..T_4 sent to the plant (M⁻¹ [u_T, u_τ])"),
    ("thrust", 1, "N", "thrust applied after the faults (NaN when the plant does not report it)"),
    ("torque", 3, "N.m", "torque applied after the faults (NaN when the plant does not report it)"),
    ("sigma_p_hat", 1, "kg", "adaptive estimate of σ_p = m / σ_T"),
    ("sigma_p_true", 1, "kg", "true σ_p = m / σ_T"),
    ("sigma_p0_hat", 3, "m/s2", "adaptive estimate of σ_p0 = (r(q) σ_T0 + wind) / m"),
    ("sigma_p0_true", 3, "m/s2", "true σ_p0"),
    ("sigma_q_hat", 3, "kg.m2", "adaptive estimate of σ_q = I / σ_τ"),
    ("sigma_q_true", 3, "kg.m2", "true σ_q (I scaled with the current mass)"),
    ("sigma_q0_hat", 3, "rad/s2", "adaptive estimate of σ_q0 = σ_τ0 / I"),
    ("sigma_q0_true", 3, "rad/s2", "true σ_q0"),
    ("mass", 1, "kg", "current mass (the plant's; the controller's nominal mass when the plant does not report it)"),
    ("outer", 1, "1", "1 at an outer (MPC) step, 0 at the inner steps between"),
    ("mpc_success", 1, "1", "1 when the last MPC solve met its tolerances"),
    ("mpc_iterations", 1, "1", "SQP iterations of the last MPC solve"),
    ("mpc_solve_ms", 1, "ms", "wall time of the last MPC solve"),
    ("mpc_fallback", 1, "1", "1 when the last outer step flew the projected Lemma-1 point instead of the MPC"),
    ("mpc_relaxed", 1, "1", "1 when the last solve relaxed the stability constraint (18e)"),
    ("mpc_cost", 1, "1", "cost (18a) of the last MPC solution"),
)


def _columns(name: str, n: int) -> list[str]:
    return [name] if n == 1 else _vec(name, n)


def _component(column: str, n: int) -> str:
    suffix = column.rsplit("_", 1)[1]
    return f"rotor {suffix}" if n == 4 else f"{suffix} component"


COLUMNS: tuple[str, ...] = tuple(c for name, n, _, _ in QUANTITIES for c in _columns(name, n))
# name -> {"unit", "meaning"} for every column (a component's meaning names its axis or rotor)
COLUMN_INFO: dict[str, dict[str, str]] = {
    c: {"unit": unit, "meaning": meaning if n == 1 else f"{meaning}; {_component(c, n)}"}
    for name, n, unit, meaning in QUANTITIES
    for c in _columns(name, n)
}
INDEX = {name: i for i, name in enumerate(COLUMNS)}


def dictionary_markdown() -> str:
    """The data dictionary as the Markdown table of docs/telemetry.md (a test keeps them equal)."""
    lines = ["| column | unit | meaning |", "| --- | --- | --- |"]
    for name, n, unit, meaning in QUANTITIES:
        columns = _columns(name, n)
        shown = f"`{columns[0]}`" if n == 1 else f"`{columns[0]}` … `{columns[-1]}`"
        lines.append(f"| {shown} | {unit} | {meaning} |")
    return "\n".join(lines) + "\n"


def span(name: str, n: int = 3) -> slice:
    """The column slice of a vector quantity, e.g. span('p') -> p_x..p_z."""
    first = INDEX[_vec(name, n)[0]]
    return slice(first, first + n)


class Telemetry:
    """A growable float64 table with named columns (preallocated in chunks: appends are O(1)).

    The space is reserved, not written (np.empty): only the filled rows are ever read, and filling
    a whole run's table up front (19 MB for 600 s) held the interpreter for 5-25 ms at every start,
    which the real-time runs already flying in a service felt as missed deadlines."""

    def __init__(self, capacity: int = 1024):
        self._data = np.empty((max(capacity, 1), len(COLUMNS)))
        self.n = 0

    def append(self, row: FloatArray) -> None:
        if self.n == self._data.shape[0]:
            grown = np.empty((2 * self.n, len(COLUMNS)))
            grown[: self.n] = self._data
            self._data = grown
        self._data[self.n] = row
        self.n += 1

    @property
    def data(self) -> FloatArray:
        """The filled rows (a view), shape (n, len(COLUMNS))."""
        return self._data[: self.n]

    def col(self, name: str) -> FloatArray:
        return self.data[:, INDEX[name]]

    def vec(self, name: str, n: int = 3) -> FloatArray:
        return self.data[:, span(name, n)]

    def to_csv(self, target: str | Path | io.TextIOBase) -> None:
        if isinstance(target, (str, Path)):
            with open(target, "w", newline="") as fh:
                self.to_csv(fh)
            return
        writer = csv.writer(target)
        writer.writerow(COLUMNS)
        for r in self.data:
            writer.writerow(_csv_cells(r))


def _csv_cells(row: FloatArray) -> list[str]:
    # repr round-trips float64 exactly, so a CSV reproduces the run bit for bit
    return ["" if np.isnan(x) else repr(float(x)) for x in row]
