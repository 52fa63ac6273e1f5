"""A plant's own vehicle: an upload that states the vehicle's mass has it set into the FMU and flown
by the controller's model, the run records which values it used and where they came from, and a
vehicle its rotors cannot hold in a hover is refused at the request with the arithmetic."""

from __future__ import annotations

import base64

import httpx
import pytest
from fmpy import read_model_description
from tests.service.helpers import TOKEN, ended, running_server, short_spec, wait_for

from quadftc.params import QuadrotorParams
from quadftc.plant import mapping as sig
from quadftc.plant.build import default_fmu

pytestmark = [pytest.mark.slow]

TABLE1 = QuadrotorParams()
HEAVIER = round(TABLE1.m * 1.05, 6)  # 5 % heavier [kg]
# rotor commands, state, start, the mass output (what the FMU flew) and the Table 1 parameters
SIGNALS = (*sig.ROTOR_COMMANDS, *sig.STATE, *sig.INITIAL_STATE, *sig.MASS, *sig.PARAMETERS)


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    auth = {"Authorization": f"Bearer {TOKEN}"}  # uploads need a token
    with (
        running_server(tmp_path_factory.mktemp("vehicle"), token=TOKEN) as (url, _),
        httpx.Client(base_url=url, timeout=120, headers=auth) as c,
    ):
        yield c


def upload(client, name: str, vehicle: dict | None = None) -> dict:
    fmu = default_fmu()
    names = {v.name for v in read_model_description(str(fmu)).modelVariables}
    body = {
        "name": name,
        "fmu_base64": base64.b64encode(fmu.read_bytes()).decode(),
        "mapping": {"signals": {s: s for s in SIGNALS if s in names}},
        "vehicle": vehicle,
    }
    r = client.post("/api/plants", json=body)
    assert r.status_code == 201, r.text
    return r.json()


def test_a_plant_without_stated_values_gives_its_fmu_parameters(client):
    plant = upload(client, "as built")
    vehicle = plant["info"]["vehicle"]
    assert {k: vehicle[k] for k in sig.PARAMETERS} == {k: getattr(TABLE1, k) for k in sig.PARAMETERS}
    assert set(vehicle["source"].values()) == {"fmu"}  # read from the FMU's start values
    r = client.post("/api/runs", json={"plant": plant["id"], "spec": short_spec(0.5)})
    assert r.status_code == 201, r.text
    run = wait_for(client, r.json()["id"], ended)
    assert run["status"] == "finished", run["error"]
    # Table 1's own values: the compiled solver serves them
    assert run["metrics"]["vehicle"]["mpc"] == "compiled"
    assert run["metrics"]["vehicle"]["source"]["m"] == "fmu"


def test_a_heavier_vehicle_flies_the_spiral_with_its_own_mass(client):
    plant = upload(client, "heavier", {"m": HEAVIER})
    assert plant["mapping"]["parameters"] == {"m": HEAVIER}  # set into the FMU at every start
    assert plant["info"]["vehicle"]["source"]["m"] == "upload"
    r = client.post("/api/runs", json={"plant": plant["id"], "scenario": "paper-nominal"})
    assert r.status_code == 201, r.text
    run = wait_for(client, r.json()["id"], ended, timeout=300)
    assert run["status"] == "finished", run["error"]
    m = run["metrics"]
    assert m["vehicle"]["m"] == HEAVIER and m["vehicle"]["source"]["m"] == "upload"
    assert m["vehicle"]["l"] == TABLE1.l and m["vehicle"]["source"]["l"] == "fmu"
    # another mass than the compiled solver's constants: the same SQP, interpreted
    assert m["vehicle"]["mpc"] == "interpreted"
    assert run["spec"]["vehicle"]["m"] == HEAVIER
    # the FMU flew the heavier vehicle (its mass output, the telemetry's mass column)
    page = client.get(f"/api/runs/{run['id']}/telemetry", params={"start": 100, "limit": 1}).json()
    assert page["rows"][0]["mass"] == pytest.approx(HEAVIER, rel=1e-12)
    # Measured in-process on the same plant: with the Table 1 mass the controller ends 0.86 m off
    # (RMSE 0.19 m, lost); with its own mass RMSE 2.7 mm and 2.4 mm at the end, as the paper's
    # vehicle (2.5 mm). 1 cm leaves room for rounding and the interpreted solver, far below a failure.
    assert m["rmse_m"] < 0.01, m["rmse_m"]
    assert m["final_err_m"] < 0.01, m["final_err_m"]
    assert m["outcome"] == "tracked"


def test_a_vehicle_too_heavy_for_its_rotors_is_refused_with_the_arithmetic(client):
    import json

    fmu = default_fmu()  # the file itself, the mapping and the vehicle in the query
    names = {v.name for v in read_model_description(str(fmu)).modelVariables}
    query = {
        "name": "too heavy",
        "mapping": json.dumps({"signals": {s: s for s in SIGNALS if s in names}}),
        "vehicle": json.dumps({"m": 10.0, "T_max": 2.0}),
    }
    headers = {"Content-Type": "application/octet-stream"}
    r = client.post("/api/plants", params=query, content=fmu.read_bytes(), headers=headers)
    assert r.status_code == 201, r.text
    plant = r.json()
    assert plant["mapping"]["parameters"] == {"m": 10.0}  # set into the FMU: it flies 10 kg
    bad = client.post("/api/plants", params={**query, "vehicle": "{"}, content=fmu.read_bytes(), headers=headers)
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["query", "vehicle"]
    before = len(client.get("/api/runs").json())
    r = client.post("/api/runs", json={"plant": plant["id"], "scenario": "paper-nominal"})
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert "m g = 10 × 9.81 = 98.1 N needs more than the 4 × T_max = 4 × 2 = 8 N the thrust set allows" in detail
    assert "'too heavy'" in detail  # the plant as the user named it
    assert len(client.get("/api/runs").json()) == before  # nothing was created


def test_a_stated_vehicle_that_is_not_the_plants_is_refused(client):
    spec = short_spec(0.5, vehicle={"m": 3.0})
    r = client.post("/api/runs", json={"plant": "builtin", "spec": spec})
    assert r.status_code == 422
    assert "the vehicle comes from the plant" in r.json()["detail"]


def test_a_campaign_on_a_vehicle_too_heavy_for_its_rotors_is_refused(client):
    plant = upload(client, "too heavy for a campaign", {"m": 10.0, "T_max": 2.0})
    body = {"name": "heavy", "scenario": "paper-nominal", "duration_s": 1.0, "plant": plant["id"]}
    r = client.post("/api/campaigns", json=body)
    assert r.status_code == 422
    assert "needs more than the 4 × T_max = 4 × 2 = 8 N" in r.json()["detail"]


def test_a_campaign_flies_the_plants_vehicle():
    from quadftc.campaign.run import PlantPaths, tasks
    from quadftc.campaign.spec import flights, parse
    from quadftc.sim.scenario import ScenarioSpec, VehicleSpec

    c = parse({"name": "heavier", "scenario": "paper-nominal", "duration_s": 1.0})
    vehicle = VehicleSpec.of({"l": TABLE1.l}, {"m": HEAVIER})
    (task,) = tasks(c, flights(c), PlantPaths(default_fmu(), None, vehicle))
    spec = ScenarioSpec.model_validate_json(task.spec_json)
    assert spec.vehicle == vehicle
    assert spec.controller_config.params.m == HEAVIER and not spec.controller_config.mpc.codegen


def test_a_campaign_on_an_fmu_file_models_the_vehicle_it_flies(tmp_path):
    import json
    import shutil

    from quadftc.campaign.run import plant_paths
    from quadftc.campaign.spec import parse

    shutil.copy(default_fmu(), tmp_path / "rig.fmu")
    signals = (*sig.ROTOR_COMMANDS, *sig.STATE, *sig.INITIAL_STATE, *sig.PARAMETERS)
    mapping = {"signals": {s: s for s in signals}, "parameters": {"m": HEAVIER}}
    (tmp_path / "rig.json").write_text(json.dumps(mapping))
    c = parse({"name": "rig", "scenario": "paper-nominal", "plant": {"fmu": "rig.fmu", "mapping": "rig.json"}})
    vehicle = plant_paths(c, tmp_path).vehicle
    assert vehicle is not None and vehicle.m == HEAVIER and vehicle.Izz == TABLE1.Izz
    assert set(vehicle.source.values()) == {"fmu"}  # what the FMU flies: its values, the mapping's m
