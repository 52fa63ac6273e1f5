"""M of eq. (2) has one source, quadftc.params: the FMU's generated allocation.h forms the same
matrix as QuadrotorParams.allocation, read from the header and seen in the wrench the FMU applies."""

from __future__ import annotations

import re
import zipfile

import numpy as np
import pytest

from quadftc.params import ALLOCATION_CONST, ALLOCATION_PER_L, QuadrotorParams
from quadftc.plant.fmu_gen import allocation_header
from quadftc.plant.runner import FmuPlant

ARMS = (QuadrotorParams().l, 0.2, 1.0, 0.75)  # [m]: Table 1 and a few others


def _table(header: str, name: str) -> np.ndarray:
    body = re.search(rf"{name}\[4\]\[4\] = \{{(.*)\}};", header).group(1)
    rows = re.findall(r"\{([^{}]*)\}", body)
    return np.array([[float(c) for c in row.split(",")] for row in rows])


@pytest.fixture(scope="module")
def shipped_header(quadrotor_fmu) -> str:
    with zipfile.ZipFile(quadrotor_fmu) as zf:
        return zf.read("sources/allocation.h").decode()


def test_generated_coefficients_form_the_python_matrix(shipped_header):
    assert shipped_header == allocation_header(ALLOCATION_CONST, ALLOCATION_PER_L)
    const, per_l = _table(shipped_header, "ALLOCATION_CONST"), _table(shipped_header, "ALLOCATION_PER_L")
    for l in ARMS:
        # the C loop's expression, in doubles: c + l * k, exact for these coefficients
        np.testing.assert_array_equal(const + l * per_l, QuadrotorParams(l=l).allocation)


def test_the_fmu_applies_m_column_by_column(quadrotor_fmu):
    """One unit rotor command per step: the applied wrench is that column of M, to the bit."""
    for l in ARMS:
        params = QuadrotorParams(l=l)
        with FmuPlant(quadrotor_fmu, params=params) as plant:
            cols = []
            for cmd in np.eye(4):
                s = plant.step(cmd)
                cols.append(np.concatenate(([s.thrust], s.torque)))
        np.testing.assert_array_equal(np.array(cols).T, params.allocation)


def test_the_header_refuses_a_matrix_of_another_shape():
    with pytest.raises(ValueError, match="4 x 4"):
        allocation_header(ALLOCATION_CONST[:3], ALLOCATION_PER_L)
