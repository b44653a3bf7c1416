"""The report in a real headless browser: Debian's chromium driven by playwright.

Every page loads with no console error, no page error and no request but for
the page itself (figures are data: URIs); every figure decodes
(naturalWidth > 0); the links between the index and the subject pages work
when clicked; hostile strings from the data show as text and never run.
"""
from __future__ import annotations

from pathlib import Path

import pytest

import report_study as study

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]

pytestmark = pytest.mark.skipif(not CHROMIUM.exists(),
                                reason="Debian's chromium is not installed (/usr/bin/chromium): apt-get install chromium")


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("browser")
    raw, out = study.build(tmp)
    assert study.report(raw, out) == 0
    return out / "reports"


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")), executable_path=str(CHROMIUM), headless=True,
            args=ARGS, viewport={"width": 1280, "height": 900})
        yield context
        context.close()


class Watched:
    """A page with every request, failure, console message, page error and dialog recorded."""

    def __init__(self, context):
        self.page = context.new_page()
        self.requests: list[str] = []
        self.failed: list[str] = []
        self.console: list[str] = []
        self.errors: list[str] = []
        self.dialogs: list[str] = []
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.page.on("requestfailed", lambda r: self.failed.append(f"{r.url} {r.failure}"))
        self.page.on("console", lambda m: self.console.append(f"{m.type}: {m.text}"))
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.on("dialog", lambda d: (self.dialogs.append(d.message), d.dismiss()))

    def close(self):
        self.page.close()


@pytest.fixture
def watched(browser):
    page = Watched(browser)
    yield page
    page.close()


def pages_of(reports: Path) -> list[Path]:
    return sorted(reports.glob("*.html"))


def test_pages_load_without_errors_or_requests_and_figures_render(reports, watched):
    assert [p.name for p in pages_of(reports)] == ["index.html", "sub-07.html", "sub-A.html"]
    for path in pages_of(reports):
        watched.requests.clear()
        response = watched.page.goto(path.as_uri(), wait_until="load")
        assert response is not None and response.ok
        images = watched.page.eval_on_selector_all(
            "img", "els => els.map(e => [e.complete, e.naturalWidth, e.naturalHeight, e.currentSrc.slice(0, 15)])")
        assert images, path.name
        for complete, width, height, source in images:
            assert complete and width > 0 and height > 0, (path.name, source)
            assert source.startswith("data:image/"), (path.name, source)
        # Only the page itself is fetched (data: URIs need no request, and may or may not be reported as one).
        assert [u for u in watched.requests if not u.startswith("data:")] == [path.as_uri()], path.name
    assert watched.failed == []
    assert [m for m in watched.console if m.startswith("error")] == []
    assert watched.errors == [] and watched.dialogs == []


def test_links_between_index_and_subject_pages_work(reports, watched):
    page = watched.page
    page.goto((reports / "index.html").as_uri())
    subjects = page.eval_on_selector_all("nav a.subject-link", "els => els.map(e => e.textContent)")
    assert subjects == ["07", "A"]
    for subject in subjects:
        page.goto((reports / "index.html").as_uri())
        page.click(f"nav a.subject-link:text-is('{subject}')")
        page.wait_for_load_state("load")
        assert page.url == (reports / f"sub-{subject}.html").as_uri()
        assert page.text_content("h1") == f"Subject {subject}"
        page.click("#back")
        page.wait_for_load_state("load")
        assert page.url == (reports / "index.html").as_uri()
    # A subject link inside a table (the Table 3.2 header) leads to the page too.
    page.click("table.grid a:text-is('Sub. A')")
    page.wait_for_load_state("load")
    assert page.url == (reports / "sub-A.html").as_uri()
    # In-page anchors scroll to their section.
    page.click("nav a[href='#qc']")
    assert page.url.endswith("sub-A.html#qc")
    # (QC is near the end of the page, so it may stop short of the top; it must be scrolled into view.)
    assert page.evaluate("window.scrollY") > 0
    assert 0 <= page.evaluate("document.getElementById('qc').getBoundingClientRect().top") < 900
    assert watched.failed == [] and watched.errors == []


def test_hostile_strings_show_as_text_and_never_run(reports, watched):
    page = watched.page
    for path in pages_of(reports):
        page.goto(path.as_uri())
        assert page.text_content(".study-name") == study.HOSTILE_NAME
        assert study.HOSTILE_NAME in page.title()
        assert page.evaluate("document.scripts.length") == 0
        # The injected <img src=x>/<img src=y> would be elements; they must be text.
        assert page.query_selector("img[src='x']") is None and page.query_selector("img[src='y']") is None
        assert page.query_selector("b") is None
    page.goto((reports / "index.html").as_uri())
    body = page.inner_text("body")
    for text in (study.HOSTILE_DESCRIPTION, study.HOSTILE_MUSCLE, study.HOSTILE_FINGER):
        assert text in body
    page.goto((reports / "sub-07.html").as_uri())
    assert study.HOSTILE_FINGER in page.inner_text("#qc ~ ul")
    assert watched.dialogs == [] and watched.errors == []
