"""The dashboard's campaigns card in a real browser: a campaign posted to the real service (flown
on its Dask engine) is listed with its progress and outcomes, and choosing it shows its
tolerance map and outcome counts, drawn by the service, and the link to its results."""

from __future__ import annotations

import httpx
import pytest
from tests.campaign.test_campaign_service import AUTH, SMALL, wait_campaign
from tests.service.helpers import TOKEN, running_server

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def test_the_campaigns_card_lists_a_campaign_and_shows_its_map(browser, tmp_path, artifacts):
    with running_server(tmp_path / "data", token=TOKEN, campaign_workers=1) as (url, _):
        with httpx.Client(base_url=url, timeout=30) as client:
            made = client.post("/api/campaigns", json=SMALL, headers=AUTH).json()
            done = wait_campaign(client, made["id"])
        assert done["status"] == "finished", done
        page = browser.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        try:
            page.goto(url + "/")
            row = page.locator(f"#campaigns tbody tr[data-id='{made['id']}']")
            row.wait_for(timeout=15_000)
            cells = row.locator("td").all_inner_texts()
            assert cells[:3] == ["api-small", "finished", "4/4"]
            counts = ", ".join(f"{n} {k}" for k, n in done["summary"]["outcomes"].items())
            assert cells[3] == counts and counts  # e.g. "4 recovered"
            row.click()
            loaded = "[...document.querySelectorAll('#campaign-figures img')]"
            page.wait_for_function(
                f"{loaded}.length === 2 && {loaded}.every((i) => i.complete && i.naturalWidth > 0)", timeout=15_000
            )
            alts = page.locator("#campaign-figures img").evaluate_all("(imgs) => imgs.map((i) => i.alt)")
            assert alts == ["outcomes.png", "map_fault.rotor__fault.effectiveness.png"]
            assert "4 flights, 0 failed" in page.inner_text("#campaign-line")
            assert page.get_attribute("#campaign-results", "href") == done["results_url"]
            page.screenshot(path=str(artifacts / "campaigns.png"), full_page=True)
        finally:
            page.close()
        assert errors == []
