"""The 2-D freeform form counts each answer in bytes and sends none over the limit.

The page's forms module in headless Chromium on its own (the files served from the
checkout through Playwright's routing, no study server): an answer of 8001 bytes (ASCII,
or 2667 CJK characters of 3 bytes) shows "too long" and is not sent; at 8000 it is.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from study.client import STATIC_DIR
from study.forms import MAX_ANSWER_BYTES

pytestmark = [pytest.mark.slow]

ORIGIN = "http://xvr.test"
FORM = {
    "type": "freeform_form",
    "ack": 0,
    "questions": [{"id": "FQ1", "text": "Why?"}, {"id": "FQ2", "text": "How?"}],
    "max_answer_bytes": MAX_ANSWER_BYTES,
}
PAGE = f"""<!doctype html><meta charset="utf-8"><div id="host"></div>
<script type="module">
import {{ showFreeform }} from '/client/js/forms.js';
window.sent = [];
const host = document.getElementById('host');
showFreeform(host, {json.dumps(FORM)}, (answers) => window.sent.push(answers));
window.ready = true;
</script>"""


def _serve(route: Any) -> None:
    path = route.request.url.removeprefix(ORIGIN)
    if path == "/form.html":
        route.fulfill(body=PAGE, content_type="text/html")
        return
    file = Path(STATIC_DIR) / path.removeprefix("/client/")
    route.fulfill(body=file.read_bytes(), content_type="text/javascript")


@pytest.mark.parametrize(
    ("too_long", "longest"),
    [("a" * 8_001, "a" * 8_000), ("\u4e2d" * 2_667, "\u4e2d" * 2_666 + "ab")],
    ids=["ascii", "cjk"],
)
def test_an_answer_over_the_byte_limit_is_counted_and_not_sent(
    client_browser: Any, too_long: str, longest: str
) -> None:
    page = client_browser.new_page()
    try:
        page.route(f"{ORIGIN}/**", _serve)
        page.goto(f"{ORIGIN}/form.html")
        page.wait_for_function("() => window.ready === true")
        page.fill("#ff-FQ1", too_long)
        assert page.text_content("#ff-FQ1-count") == "8001 of 8000 bytes: too long by 1"
        page.click("#freeform-submit")
        assert "too long" in str(page.text_content("#form-problem"))
        assert page.evaluate("() => window.sent") == []
        page.fill("#ff-FQ1", longest)
        assert page.text_content("#ff-FQ1-count") == "8000 of 8000 bytes"
        page.click("#freeform-submit")
        assert page.evaluate("() => window.sent") == [{"FQ1": longest, "FQ2": ""}]
    finally:
        page.close()
