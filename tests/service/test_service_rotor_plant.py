"""A plant that takes rotor thrusts only (the built-in FMU uploaded with a mapping of its rotor
commands, state and initial state, nothing else): the runner applies the paper's wrench faults
through the allocation M, and a disturbance it has no inputs for is refused at the request."""

from __future__ import annotations

import base64

import httpx
import pytest
from fmpy import read_model_description
from tests.service.helpers import TOKEN, ended, running_server, short_spec, wait_for

from quadftc.api.plants import FMU_FILE
from quadftc.api.settings import Settings
from quadftc.plant import mapping as sig
from quadftc.plant.build import default_fmu

pytestmark = [pytest.mark.slow]

ROTOR_ONLY = (*sig.ROTOR_COMMANDS, *sig.STATE, *sig.INITIAL_STATE)


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("rotor-plant")


@pytest.fixture(scope="module")
def client(data_dir):
    auth = {"Authorization": f"Bearer {TOKEN}"}  # uploads need a token
    with (
        running_server(data_dir, token=TOKEN) as (url, _),
        httpx.Client(base_url=url, timeout=120, headers=auth) as c,
    ):
        yield c


def upload(client, name: str, signals) -> httpx.Response:
    fmu = default_fmu()
    names = {v.name for v in read_model_description(str(fmu)).modelVariables}
    mapping = {"signals": {s: s for s in signals if s in names}}
    body = {"name": name, "fmu_base64": base64.b64encode(fmu.read_bytes()).decode(), "mapping": mapping}
    return client.post("/api/plants", json=body)


@pytest.fixture(scope="module")
def rotor_plant(client) -> dict:
    r = upload(client, "rotor only", ROTOR_ONLY)
    assert r.status_code == 201, r.text
    plant = r.json()
    assert plant["info"]["missing_inputs"] == ["wind", "mass_rate"]
    assert plant["info"]["missing_initial"] == []
    return plant


def fly(client, plant: str, **body) -> dict:
    r = client.post("/api/runs", json={"plant": plant, **body})
    assert r.status_code == 201, r.text
    run = wait_for(client, r.json()["id"], ended, timeout=300)
    assert run["status"] == "finished", run["error"]
    return run


def test_the_paper_fault_on_a_rotor_input_plant_flies_as_on_the_built_in_one(client, rotor_plant):
    builtin = fly(client, "builtin", scenario="paper-fault")["metrics"]
    rotor = fly(client, rotor_plant["id"], scenario="paper-fault")["metrics"]
    # The faulty wrench is formed in numpy (M^-1 of it commanded) instead of in the FMU's C:
    # the two flights differ by rounding, far below a millimetre.
    for key in ("rmse_m", "rmse_post_fault_m", "max_err_post_fault_m", "final_err_m"):
        assert rotor[key] == pytest.approx(builtin[key], abs=1e-3), key
    assert rotor["fault_time_s"] == builtin["fault_time_s"] == 15.0


def test_a_gust_on_a_plant_without_wind_inputs_is_refused_up_front(client, rotor_plant):
    gust = {"kind": "gust", "at_s": 0.5, "peak_n": [1.0, 0.0, 0.0], "duration_s": 0.5}
    before = len(client.get("/api/runs").json())
    r = client.post("/api/runs", json={"spec": short_spec(1.0, faults=[gust]), "plant": rotor_plant["id"]})
    assert r.status_code == 422
    assert "gust" in r.json()["detail"] and "no wind inputs" in r.json()["detail"]
    assert "rotor only" in r.json()["detail"]  # the plant as the user named it
    assert len(client.get("/api/runs").json()) == before  # nothing was created

    run_id = client.post("/api/runs", json={"spec": short_spec(20.0), "mode": "realtime", "plant": rotor_plant["id"]})
    run_id = run_id.json()["id"]
    wait_for(client, run_id, lambda run: run["k"] > 5)
    live = client.post(f"/api/runs/{run_id}/faults", json={k: v for k, v in gust.items() if k != "at_s"})
    assert live.status_code == 422 and "no wind inputs" in live.json()["detail"]
    mass = client.post(f"/api/runs/{run_id}/faults", json={"kind": "mass_rate", "rate_kg_s": -0.01})
    assert mass.status_code == 422 and "mass rate" in mass.json()["detail"]
    wrench = client.post(f"/api/runs/{run_id}/faults", json={"kind": "wrench", "sigma_T": 0.95})
    assert wrench.status_code == 201, wrench.text  # applied through M: the run flies on
    wait_for(client, run_id, lambda run: run["k"] > wrench.json()["k"] + 25)
    assert client.get(f"/api/runs/{run_id}").json()["status"] == "running"
    assert client.post(f"/api/runs/{run_id}/stop").json()["status"] == "stopped"


def test_a_gust_on_the_built_in_plant_is_accepted(client):
    gust = {"kind": "gust", "at_s": 0.2, "peak_n": [0.5, 0.0, 0.0], "duration_s": 0.3}
    run = fly(client, "builtin", spec=short_spec(0.6, faults=[gust]))
    assert run["k"] == 30


def test_an_upload_without_start_parameters_is_refused_in_the_users_terms(client, data_dir):
    r = upload(client, "no start", (*sig.ROTOR_COMMANDS, *sig.STATE))
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert "no initial-state parameters p0_x, p0_y, p0_z, v0_x, v0_y, v0_z" in detail, detail
    assert "'no start'" in detail  # the plant as the user named it
    assert str(data_dir) not in detail and "mapping.json" not in detail and "embedded-" not in detail


def test_a_start_the_plant_cannot_be_told_is_refused_at_the_request(client):
    r = upload(client, "level start only", (*sig.ROTOR_COMMANDS, *sig.STATE, *sig.INITIAL_STATE[:6]))
    assert r.status_code == 201, r.text
    plant = r.json()
    assert plant["info"]["missing_initial"] == list(sig.INITIAL_STATE[6:])
    tilted = short_spec(0.5, initial={"p": [0.0, 0.0, 1.0], "v": [0.0, 0.0, 0.0], "q": [0.1, 0.0, 0.0]})
    refused = client.post("/api/runs", json={"spec": tilted, "plant": plant["id"]})
    assert refused.status_code == 422
    assert "no initial-state parameters for phi0 = 0.1" in refused.json()["detail"]
    assert "level start only" in refused.json()["detail"]
    fly(client, plant["id"], spec=short_spec(0.5))  # a level start at rest is fine


def test_a_plant_that_cannot_start_says_why_in_the_users_terms(client, data_dir):
    r = upload(client, "vanishing", ROTOR_ONLY)
    assert r.status_code == 201, r.text
    plant = r.json()
    fmu = Settings(data_dir=data_dir).plants_dir / plant["id"] / FMU_FILE
    fmu.write_bytes(b"not a zip any more")  # the file broke after its check
    created = client.post("/api/runs", json={"spec": short_spec(0.5), "plant": plant["id"]})
    assert created.status_code == 201, created.text
    run = wait_for(client, created.json()["id"], ended)
    assert run["status"] == "failed"
    error = run["error"]
    assert error.startswith("the plant could not start: cannot read FMU the FMU of plant 'vanishing'"), error
    assert "File is not a zip file" in error  # the plant's own reason
    assert str(data_dir) not in error and "embedded-" not in error and "refused run" not in error
