"""What the adaptive laws can learn along a flight, from its telemetry (pure numpy).

The translational model the laws (17) adapt is p_ddot = -g e3 + r(q) u_T / sigma_p + sigma_p0
(11): the unknowns theta = (1/sigma_p, sigma_p0) enter through the regressor Phi = [r(q) u_T, I3].
The rotation's (23) per axis: omega_dot_i = f_i + u_tau_i / sigma_qi + sigma_q0i, regressor
[u_tau_i, 1]. A combination of unknowns is identifiable along the flight only if the regressor
excites it (persistence of excitation): the smallest eigenvalue of the regressor's Gram matrix,
relative to its largest, measures that. The model error the controller actually works against
is the acceleration mismatch, e_a = r u_T (1/sigma_p_hat - 1/sigma_p) + sigma_p0_hat - sigma_p0
(and e_alpha likewise for the rotation): it can be small while each estimate is far off.
"""

from __future__ import annotations

import numpy as np

from quadftc.sim.telemetry import INDEX, span
from quadftc.types import FloatArray

G = 9.81  # only for the tilt-to-acceleration reading of the attitude offset [m/s^2]


def thrust_directions(q: FloatArray) -> FloatArray:
    """r(q) of (1a) for every row of q (n, 3)."""
    phi, th, psi = q[:, 0], q[:, 1], q[:, 2]
    return np.stack(
        [
            np.sin(th) * np.cos(psi) * np.cos(phi) + np.sin(psi) * np.sin(phi),
            np.sin(th) * np.sin(psi) * np.cos(phi) - np.cos(psi) * np.sin(phi),
            np.cos(th) * np.cos(phi),
        ],
        axis=1,
    )


def _gram_ratio(phi: FloatArray) -> tuple[float, list[float]]:
    """(lambda_min / lambda_max of the Gram matrix of the column-normalised regressor, the
    eigenvector of lambda_min): 1 is perfectly excited, 0 not at all. phi: (n, k, p) or (n, p)."""
    rows = phi.reshape(-1, phi.shape[-1])  # sum_t Phi^T Phi = rows^T rows
    scale = np.sqrt(np.mean(rows**2, axis=0))
    scale[scale == 0] = 1.0
    normed = rows / scale
    w, v = np.linalg.eigh(normed.T @ normed / rows.shape[0])
    return float(w[0] / w[-1]), [float(x) for x in v[:, 0]]


def excitation(data: FloatArray, t_from: float) -> dict:
    """Persistence of excitation after t_from [s]: the translation's 4 unknowns together, each
    rotation axis's 2, and how much u_T r_z varies (the thrust gain and the vertical bias are
    told apart only by that variation)."""
    after = data[:, INDEX["t"]] >= t_from
    d = data[after]
    r_uT = thrust_directions(d[:, span("q")]) * d[:, INDEX["uT"], None]
    n = d.shape[0]
    phi = np.zeros((n, 3, 4))
    phi[:, :, 0] = r_uT
    phi[:, :, 1:] = np.eye(3)
    ratio_p, weak_p = _gram_ratio(phi)
    vert = r_uT[:, 2]
    rot = {}
    u_tau = d[:, span("u_tau")]
    for i, axis in enumerate("xyz"):
        ratio, weak = _gram_ratio(np.stack([u_tau[:, i], np.ones(n)], axis=1))
        rot[axis] = {"gram_ratio": ratio, "weakest": weak, "u_tau_mean": float(u_tau[:, i].mean())}
    return {
        "t_from_s": t_from,
        "translation_gram_ratio": ratio_p,
        "translation_weakest": weak_p,  # over (1/sigma_p, sigma_p0_x, sigma_p0_y, sigma_p0_z)
        "uT_rz_variation": float(vert.std() / abs(vert.mean())),
        "rotation": rot,
    }


def mismatch(data: FloatArray, t_from: float) -> dict:
    """Means after t_from of what the controller works against and of each estimate's error."""
    after = data[:, INDEX["t"]] >= t_from
    d = data[after]
    r_uT = thrust_directions(d[:, span("q")]) * d[:, INDEX["uT"], None]
    inv_gap = 1.0 / d[:, INDEX["sigma_p_hat"]] - 1.0 / d[:, INDEX["sigma_p_true"]]
    e_p0 = d[:, span("sigma_p0_hat")] - d[:, span("sigma_p0_true")]
    e_a = r_uT * inv_gap[:, None] + e_p0
    u_tau = d[:, span("u_tau")]
    e_q0 = d[:, span("sigma_q0_hat")] - d[:, span("sigma_q0_true")]
    e_alpha = u_tau * (1.0 / d[:, span("sigma_q_hat")] - 1.0 / d[:, span("sigma_q_true")]) + e_q0
    e_q = d[:, span("q")] - d[:, span("qr")]
    last = data[-1]
    return {
        "t_from_s": t_from,
        "accel_mismatch_mps2": [float(x) for x in e_a.mean(axis=0)],
        "sigma_p0_error_mps2": [float(x) for x in e_p0.mean(axis=0)],
        "thrust_gain_term_mps2": [float(x) for x in (r_uT * inv_gap[:, None]).mean(axis=0)],
        "ang_accel_mismatch_radps2": [float(x) for x in e_alpha.mean(axis=0)],
        "sigma_q0_error_radps2": [float(x) for x in e_q0.mean(axis=0)],
        "attitude_offset_rad": [float(x) for x in e_q.mean(axis=0)],
        # a steady tilt offset delta tilts the thrust: about g delta of lateral acceleration
        "attitude_offset_as_accel_mps2": [float(G * x) for x in e_q.mean(axis=0)[:2]],
        "final": final_estimates(last),
    }


def final_estimates(row: FloatArray) -> dict:
    """Each estimate and its true value in one telemetry row."""

    def pair(hat: str, true: str) -> dict:
        return {"hat": [float(x) for x in row[span(hat)]], "true": [float(x) for x in row[span(true)]]}

    return {
        "sigma_p": {"hat": float(row[INDEX["sigma_p_hat"]]), "true": float(row[INDEX["sigma_p_true"]])},
        "sigma_p0": pair("sigma_p0_hat", "sigma_p0_true"),
        "sigma_q": pair("sigma_q_hat", "sigma_q_true"),
        "sigma_q0": pair("sigma_q0_hat", "sigma_q0_true"),
    }


def final_errors(data: FloatArray) -> dict:
    """The estimates' errors at the end of the flight: |sigma_p|, and the norms of the vectors."""
    row = data[-1]
    return {
        "sigma_p": float(abs(row[INDEX["sigma_p_hat"]] - row[INDEX["sigma_p_true"]])),
        "sigma_p0": float(np.linalg.norm(row[span("sigma_p0_hat")] - row[span("sigma_p0_true")])),
        "sigma_q": float(np.linalg.norm(row[span("sigma_q_hat")] - row[span("sigma_q_true")])),
        "sigma_q0": float(np.linalg.norm(row[span("sigma_q0_hat")] - row[span("sigma_q0_true")])),
    }
