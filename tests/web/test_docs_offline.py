"""/docs and /redoc in a real browser with the outside world cut off: every request the pages make
must go to the service itself (Swagger UI and ReDoc are served by it), and the pages must render
the API's operations, not the blank page a CDN-loaded Swagger UI leaves on a machine offline."""

from __future__ import annotations

import pytest
from tests.service.helpers import running_server

pytestmark = [pytest.mark.browser]


@pytest.fixture(scope="module")
def service_url(tmp_path_factory):
    with running_server(tmp_path_factory.mktemp("docs-data")) as (url, _):
        yield url


def offline_page(browser, base: str):
    """A page whose requests outside `base` are aborted (as without internet) and recorded."""
    context = browser.new_context()
    page = context.new_page()
    page.outside = []
    page.errors = []
    page.on("pageerror", lambda e: page.errors.append(str(e)))

    def route(r) -> None:
        if r.request.url.startswith(base + "/"):
            r.continue_()
        else:
            page.outside.append(r.request.url)
            r.abort()

    page.route("**/*", route)
    return context, page


def test_swagger_ui_renders_with_no_request_leaving_the_service(browser, service_url):
    context, page = offline_page(browser, service_url)
    try:
        page.goto(service_url + "/docs")
        page.wait_for_selector(".swagger-ui .info .title", timeout=15_000)
        assert "quadftc" in page.inner_text(".swagger-ui .info .title")
        page.wait_for_selector(".opblock", timeout=15_000)
        paths = page.eval_on_selector_all(".opblock-summary-path", "els => els.map(e => e.textContent)")
        assert "/api/runs" in [p.replace("\u200b", "") for p in paths]  # Swagger UI breaks paths with zero-width spaces
        assert page.outside == [], f"requests left the service: {page.outside}"
        assert page.errors == []
    finally:
        context.close()


def test_redoc_renders_with_no_request_leaving_the_service(browser, service_url):
    context, page = offline_page(browser, service_url)
    try:
        page.goto(service_url + "/redoc")
        page.wait_for_selector("h1", timeout=15_000)
        assert "quadftc" in page.inner_text("h1")
        page.wait_for_selector("h2:has-text('Create Run')", timeout=15_000)  # POST /api/runs
        # ReDoc's script asks for its own attribution logo from its makers' site (no option turns
        # that off); the page renders without it, and nothing else leaves the service.
        assert [u for u in page.outside if not u.endswith("/logo-mini.svg")] == [], page.outside
    finally:
        context.close()
