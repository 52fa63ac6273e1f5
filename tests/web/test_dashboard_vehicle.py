"""The dashboard shows the vehicle a run's controller modelled: each nominal value with where it
came from, and whether the MPC ran compiled or interpreted. A plant uploaded 5 % heavier than
Table 1 flies a short hover on a real service; its run is opened in real headless Chromium."""

from __future__ import annotations

import base64

import httpx
import pytest
from fmpy import read_model_description
from tests.service.helpers import TOKEN, ended, running_server, short_spec, wait_for

from quadftc.params import QuadrotorParams
from quadftc.plant import mapping as sig
from quadftc.plant.build import default_fmu

pytestmark = [pytest.mark.browser, pytest.mark.slow]

TABLE1 = QuadrotorParams()
HEAVIER = round(TABLE1.m * 1.05, 6)  # 5 % heavier [kg]
SIGNALS = (*sig.ROTOR_COMMANDS, *sig.STATE, *sig.INITIAL_STATE, *sig.MASS, *sig.PARAMETERS)


def test_the_run_shows_the_vehicle_its_controller_modelled(tmp_path, page, artifacts):
    auth = {"Authorization": f"Bearer {TOKEN}"}  # uploads need a token
    fmu = default_fmu()
    names = {v.name for v in read_model_description(str(fmu)).modelVariables}
    with (
        running_server(tmp_path / "data", token=TOKEN) as (url, _),
        httpx.Client(base_url=url, timeout=120, headers=auth) as client,
    ):
        body = {
            "name": "heavier",
            "fmu_base64": base64.b64encode(fmu.read_bytes()).decode(),
            "mapping": {"signals": {s: s for s in SIGNALS if s in names}},
            "vehicle": {"m": HEAVIER, "T_max": 9.0},
        }
        r = client.post("/api/plants", json=body)
        assert r.status_code == 201, r.text
        r = client.post("/api/runs", json={"plant": r.json()["id"], "spec": short_spec(0.5)})
        assert r.status_code == 201, r.text
        run = wait_for(client, r.json()["id"], ended)
        assert run["status"] == "finished", run["error"]

        page.add_init_script(f"localStorage.setItem('quadftc.token', {TOKEN!r})")
        page.goto(url + "/")
        page.wait_for_selector("body[data-ready='1']", timeout=15_000)
        page.click(f"#runs tbody tr[data-run='{run['id']}']")
        page.wait_for_selector("#run-vehicle [data-param='m']", timeout=10_000)
        page.screenshot(path=str(artifacts / "vehicle.png"), full_page=True)
        shown = {
            item.get_attribute("data-param"): (item.inner_text(), item.get_attribute("data-source"))
            for item in page.locator("#run-vehicle [data-param]").all()
        }
    vehicle = run["metrics"]["vehicle"]
    assert shown["m"] == (f"m [kg] {HEAVIER:.5g} (upload)", "upload")  # stated in the upload
    assert shown["l"] == (f"l [m] {TABLE1.l:.5g} (FMU)", "fmu")  # read from the FMU's parameter
    assert shown["g"] == ("g [m/s²] 9.81 (FMU)", "fmu")
    assert shown["Ixx"][1] == vehicle["source"]["Ixx"] == "fmu"
    assert shown["T_max"] == ("T_max [N] 9 (upload)", "upload")
    assert set(shown) == {"m", "l", "g", "Ixx", "Iyy", "Izz", "T_max", "mpc"}
    # another mass than the compiled solver's constants: the interpreted solver flew, and says so
    assert vehicle["mpc"] == "interpreted"
    assert shown["mpc"] == ("MPC interpreted (CasADi's virtual machine)", "interpreted")
    assert not [line for line in page.console_log if line.startswith(("pageerror", "error"))], page.console_log
