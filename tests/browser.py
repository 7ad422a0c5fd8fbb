"""Headless Chromium for the report's layout tests (Debian's browser, driven by playwright).

The browser is the system's (``/usr/bin/chromium``, Debian's ``chromium`` package: .ci/
system-deps installs it); playwright never downloads one. Without it (or without
playwright) the tests skip, and under ``CDMGEN_REQUIRE_TOOLS=1`` (CI) they fail.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = Path(os.environ.get("CDMGEN_CHROMIUM", "/usr/bin/chromium"))
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run"]
#: The window the report must fit (issue 19: read at 1,300 px).
WIDTH = 1300

# Every element whose box leaves the window: [tag, id or class, left, right, text].
OVERFLOW_JS = """(width) => {
  const out = [];
  for (const e of document.querySelectorAll('body, body *')) {
    const r = e.getBoundingClientRect();
    if (r.width === 0 && r.height === 0) continue;   // not rendered
    if (r.right > width + 0.5 || r.left < -0.5) {
      out.push([e.tagName, e.id || e.className || '', Math.round(r.left), Math.round(r.right),
                (e.textContent || '').trim().slice(0, 60)]);
    }
  }
  return out;
}"""


def require_browser() -> None:
    """Skip (fail under CDMGEN_REQUIRE_TOOLS) without the system Chromium or playwright."""
    missing = []
    if not CHROMIUM.is_file():
        missing.append(f"{CHROMIUM} (Debian package chromium)")
    if importlib.util.find_spec("playwright") is None:
        missing.append("playwright (pip install -e '.[dev]')")
    if not missing:
        return
    if os.environ.get("CDMGEN_REQUIRE_TOOLS"):
        pytest.fail(f"{' and '.join(missing)} required (CDMGEN_REQUIRE_TOOLS is set) but not "
                    "installed")
    pytest.skip(f"{' and '.join(missing)} not installed")


@contextmanager
def chromium() -> Iterator[Any]:
    """A launched headless Chromium (playwright's Browser), closed on exit."""
    require_browser()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=FLAGS)
        try:
            yield browser
        finally:
            browser.close()


def open_page(browser: Any, path: Path, width: int = WIDTH) -> Any:
    """A new page of ``width`` px showing the file ``path``."""
    page = browser.new_page(viewport={"width": width, "height": 1000})
    page.goto(path.resolve().as_uri())
    page.wait_for_load_state("load")
    return page


def open_details(page: Any) -> int:
    """Open every ``<details>`` of the page; returns how many."""
    return int(page.evaluate(
        "() => { const d = document.querySelectorAll('details'); "
        "d.forEach(x => x.open = true); return d.length; }"))


def overflow(page: Any, width: int = WIDTH) -> tuple[int, list[list[Any]]]:
    """The page's scroll width and every element whose box leaves a ``width`` px window."""
    sw = int(page.evaluate("document.documentElement.scrollWidth"))
    return sw, list(page.evaluate(OVERFLOW_JS, width))
