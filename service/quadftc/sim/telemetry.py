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


COLUMNS: tuple[str, ...] = tuple(
    ["k", "t"]
    + _vec("p")
    + _vec("pd")
    + _vec("v")
    + _vec("vd")
    + _vec("q")
    + _vec("qr")
    + _vec("omega")
    + ["err"]
    + ["uT"]
    + _vec("u_tau")
    + _vec("rotor", 4)
    + ["thrust"]
    + _vec("torque")
    + ["sigma_p_hat", "sigma_p_true"]
    + _vec("sigma_p0_hat")
    + _vec("sigma_p0_true")
    + _vec("sigma_q_hat")
    + _vec("sigma_q_true")
    + _vec("sigma_q0_hat")
    + _vec("sigma_q0_true")
    + ["mass", "outer", "mpc_success", "mpc_iterations", "mpc_solve_ms", "mpc_fallback", "mpc_relaxed", "mpc_cost"]
)
INDEX = {name: i for i, name in enumerate(COLUMNS)}


def span(name: str, n: int = 3) -> slice:
    """The column slice of a vector quantity, e.g. span('p') -> p_x..p_z."""
    first = INDEX[_vec(name, n)[0]]
    return slice(first, first + n)


class Telemetry:
    """A growable float64 table with named columns (preallocated in chunks: appends are O(1))."""

    def __init__(self, capacity: int = 1024):
        self._data = np.full((max(capacity, 1), len(COLUMNS)), np.nan)
        self.n = 0

    def append(self, row: FloatArray) -> None:
        if self.n == self._data.shape[0]:
            grown = np.full((2 * self.n, len(COLUMNS)), np.nan)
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
