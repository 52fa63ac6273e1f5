"""An FMI 3.0 plant through the service: uploaded over a real socket, checked in the child
process, flown by the default (process, Zenoh) engine, with the built-in FMI 2.0 plant's telemetry."""

from __future__ import annotations

import base64

import httpx
import numpy as np
from tests.export.mcap_read import table_from_csv
from tests.service.helpers import TOKEN, ended, running_server, wait_for

from quadftc.sim.telemetry import COLUMNS

AUTH = {"Authorization": f"Bearer {TOKEN}"}
WALL_CLOCK = {"mpc_solve_ms"}  # measures the machine, not the flight


def test_an_uploaded_fmi3_plant_flies_the_paper_fault_like_the_builtin(tmp_path, quadrotor_fmu3):
    with (
        running_server(tmp_path / "data", token=TOKEN) as (url, _),
        httpx.Client(base_url=url, timeout=120, headers=AUTH) as client,
    ):
        up = client.post(
            "/api/plants",
            json={"name": "quadrotor fmi3", "fmu_base64": base64.b64encode(quadrotor_fmu3.read_bytes()).decode()},
        )
        assert up.status_code == 201, up.text
        plant = up.json()
        assert plant["info"]["fmi_version"] == "3.0"
        tables = {}
        for name in ("builtin", plant["id"]):
            r = client.post("/api/runs", json={"scenario": "paper-fault", "duration_s": 16.0, "plant": name})
            assert r.status_code == 201, r.text
            run = wait_for(client, r.json()["id"], ended, timeout=300)
            assert run["status"] == "finished", run["error"]
            csv_text = client.get(f"/api/runs/{run['id']}/telemetry", params={"format": "csv"}).text
            tables[name] = (table_from_csv(csv_text), run["metrics"])
    (t2, m2), (t3, m3) = tables["builtin"], tables[plant["id"]]
    keep = [i for i, c in enumerate(COLUMNS) if c not in WALL_CLOCK]
    assert len(t3) == 800  # 16 s at Δ = 0.02 s, past the fault at 15 s
    np.testing.assert_array_equal(t3[:, keep], t2[:, keep])  # one model.c: the same doubles
    assert m3["rmse_m"] == m2["rmse_m"]
