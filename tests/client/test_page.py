"""The served page: everything from its own origin, and what the headset downloads."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any
from urllib.parse import urlsplit

import pytest

from study.client import IMMUTABLE
from tests.client.harness import ClientStudy, Quest

pytestmark = [pytest.mark.network, pytest.mark.slow]

# What the page's Resource Timing saw: bytes over the wire per file, 0 from the cache.
RESOURCES = """() => performance.getEntriesByType('resource').map((r) => ({
  url: r.name, transfer: r.transferSize, body: r.encodedBodySize, size: r.decodedBodySize,
}))"""


def test_page_makes_no_request_outside_its_origin(
    short_study: ClientStudy, open_quest: Callable[..., Quest]
) -> None:
    requests: list[str] = []
    responses: dict[str, dict[str, Any]] = {}
    quest = open_quest("about:blank")
    quest.page.on("request", lambda request: requests.append(request.url))

    def record(request: Any) -> None:
        response = request.response()
        responses[request.url] = {
            "wire": request.sizes()["responseBodySize"],
            "size": len(response.body()),
            "encoding": response.headers.get("content-encoding"),
            "cache": response.headers.get("cache-control"),
        }

    quest.page.on("requestfinished", record)
    quest.page.goto(short_study.page_url())
    quest.wait_phase("paused")  # connected: the session waits for consent
    quest.page.wait_for_load_state("networkidle")
    origin = urlsplit(short_study.origin)
    outside = [
        url for url in requests
        if urlsplit(url).netloc != origin.netloc and not url.startswith("data:")
    ]  # fmt: skip
    assert outside == []
    assert any(url.endswith("three.module.js") for url in requests)
    wire = sum(r["wire"] for r in responses.values())
    size = sum(r["size"] for r in responses.values())
    print(f"page weight: {wire} bytes over the wire ({size} decoded) in {len(responses)} responses")
    for url, r in sorted(responses.items(), key=lambda item: -item[1]["wire"]):
        print(f"  {r['wire']:>9} {r['size']:>9} {r['encoding'] or '-':>5} {urlsplit(url).path}")
    vendored = {url: r for url, r in responses.items() if "/client/vendor/" in url}
    assert len(vendored) == 4, sorted(vendored)  # three.module, three.core, two fonts
    for url, r in vendored.items():
        assert r["cache"] == IMMUTABLE, url
        if url.endswith(".js"):
            assert r["encoding"] == "gzip" and r["wire"] < r["size"] / 4, (url, r)
    assert wire < 700_000
    first_frame = _first_frame_ms(quest)

    # a second visit takes every vendored file from the browser's cache
    quest.page.remove_listener("requestfinished", record)
    quest.page.goto(short_study.page_url())
    quest.wait_phase("paused")
    quest.page.wait_for_function(
        f"() => ({RESOURCES})().filter((r) => r.url.includes('/client/vendor/')).length >= 4"
    )
    again = [r for r in quest.page.evaluate(RESOURCES) if "/client/vendor/" in r["url"]]
    assert len(again) == 4 and all(r["transfer"] == 0 for r in again), again
    cached = _first_frame_ms(quest)
    print(f"first frame: {first_frame:.0f} ms after navigation, {cached:.0f} ms from the cache")


def _first_frame_ms(quest: Quest) -> float:
    """When the app drew its first frame (its performance mark), ms after the navigation."""
    quest.page.wait_for_function("() => performance.getEntriesByName('xvr-first-frame').length")
    return float(
        quest.page.evaluate("() => performance.getEntriesByName('xvr-first-frame')[0].startTime")
    )
