"""What the browser tests share: finding Chromium, skipping without it, a page, the status line.

Imported at the top of a browser test module: :func:`require_browser` skips that module,
with the reason, when Chromium or Playwright is missing outside CI; in CI (``CI=true``)
a missing browser is a failure.
"""

import os
import re
import time
from pathlib import Path

import pytest

#: Debian's Chromium, or $FINKEN_CHROMIUM (tests/test_hardening.py points it at a missing file).
CHROMIUM = os.environ.get("FINKEN_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run"]  # fmt: skip
IN_CI = os.environ.get("CI", "").lower() == "true"
ARTIFACTS = Path(os.environ.get("FINKEN_ARTIFACTS", Path(__file__).resolve().parent.parent / "artifacts"))


def _need(condition: bool, reason: str) -> None:
    if not condition:
        if IN_CI:
            pytest.fail(f"{reason} (CI=true: the browser tests must run; .ci/run installs chromium)")
        pytest.skip(reason, allow_module_level=True)


def require_browser():
    """Playwright's ``sync_playwright``, or the calling test module skipped (failed in CI) with the reason."""
    _need(os.path.exists(CHROMIUM), f"{CHROMIUM} is absent (apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:  # pragma: no cover - the test extra installs it
        sync_playwright = None
    _need(sync_playwright is not None, "playwright is not installed (pip install -e '.[test]')")
    return sync_playwright


def open_page(sync_playwright, profile: Path):
    """A headless page that records every request and websocket it opens (a generator for a fixture)."""
    with sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            str(profile), executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS,
            viewport={"width": 1400, "height": 900},
        )  # fmt: skip
        try:
            page = context.new_page()
            page.requests, page.websockets = [], []
            page.on("request", lambda request: page.requests.append(request.url))
            page.on("websocket", lambda ws: page.websockets.append(ws.url))
            yield page
        finally:
            context.close()


def status(page) -> str:
    return page.locator("p", has_text="sim time").first.inner_text()


def status_number(page, label: str) -> float:
    match = re.search(rf"{label}\s+([-\d.]+)", status(page))
    assert match, status(page)
    return float(match.group(1))


def wait_for(predicate, timeout=30.0, what="condition"):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            if predicate():
                return
        except Exception:  # the element may not be there yet
            pass
        time.sleep(0.05)
    assert predicate(), f"timed out waiting for {what}"
