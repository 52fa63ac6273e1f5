"""A plant uploaded before its check recorded what a run needs (the disturbances it has no inputs
for, the start it cannot be given, its vehicle) is checked again when a run first asks for it, and
keeps the result: its runs are refused up front like a new upload's. The service is stopped, the
stored record stripped back to what an older service wrote, and a service started on it again."""

from __future__ import annotations

import base64
import json
import sqlite3

import httpx
import pytest
from fmpy import read_model_description
from tests.service.helpers import TOKEN, running_server, short_spec

from quadftc.api.plants import CHECKED
from quadftc.plant import mapping as sig
from quadftc.plant.build import default_fmu

pytestmark = [pytest.mark.slow]

# rotor commands, the state, the start without the body rates: no wind or mass-rate inputs
SIGNALS = (*sig.ROTOR_COMMANDS, *sig.STATE, *sig.INITIAL_STATE[:9])
AUTH = {"Authorization": f"Bearer {TOKEN}"}  # uploads need a token


def test_an_upload_stored_without_its_checks_is_checked_when_a_run_asks_for_it(tmp_path):
    data = tmp_path / "data"
    fmu = default_fmu()
    names = {v.name for v in read_model_description(str(fmu)).modelVariables}
    body = {
        "name": "old rig",
        "fmu_base64": base64.b64encode(fmu.read_bytes()).decode(),
        "mapping": {"signals": {s: s for s in SIGNALS if s in names}},
    }
    with running_server(data, token=TOKEN) as (url, _), httpx.Client(base_url=url, timeout=60, headers=AUTH) as c:
        r = c.post("/api/plants", json=body)
        assert r.status_code == 201, r.text
        plant = r.json()
    with sqlite3.connect(data / "quadftc.sqlite3") as db:  # what a service before these checks stored
        info = {k: v for k, v in plant["info"].items() if k not in CHECKED}
        db.execute("UPDATE plants SET info = ? WHERE id = ?", (json.dumps(info), plant["id"]))

    with running_server(data, token=TOKEN) as (url, _), httpx.Client(base_url=url, timeout=60, headers=AUTH) as c:
        assert not set(CHECKED) & set(c.get(f"/api/plants/{plant['id']}").json()["info"])  # as it was stored
        gust = {"kind": "gust", "at_s": 0.5, "peak_n": [1.0, 0.0, 0.0], "duration_s": 0.5}
        r = c.post("/api/runs", json={"plant": plant["id"], "spec": short_spec(1.0, faults=[gust])})
        assert r.status_code == 422, r.text  # it once flew to 0.5 s and failed there
        assert r.json()["detail"] == (
            f"a gust fault cannot be applied to plant 'old rig' ({plant['id']}): it has no wind inputs "
            "(wind_x, wind_y, wind_z)"
        )
        spinning = short_spec(1.0, initial={"p": [0, 0, 1], "v": [0, 0, 0], "omega": [0.1, 0, 0]})
        r = c.post("/api/runs", json={"plant": plant["id"], "spec": spinning})
        assert r.status_code == 422 and "no initial-state parameters for omega0_x = 0.1" in r.json()["detail"]
        again = c.get(f"/api/plants/{plant['id']}").json()["info"]  # kept: checked once
        assert {k: again[k] for k in CHECKED} == {k: plant["info"][k] for k in CHECKED}
        assert not c.get("/api/runs").json()  # nothing was created
