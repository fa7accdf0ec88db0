"""The served page: everything from its own origin, and what the headset downloads."""

from __future__ import annotations

from collections.abc import Callable
from urllib.parse import urlsplit

import pytest

from tests.client.harness import ClientStudy, Quest

pytestmark = [pytest.mark.network, pytest.mark.slow]


def test_page_makes_no_request_outside_its_origin(
    short_study: ClientStudy, open_quest: Callable[..., Quest]
) -> None:
    requests: list[str] = []
    weight: dict[str, int] = {}
    quest = open_quest("about:blank")
    quest.page.on("request", lambda request: requests.append(request.url))

    def sized(response: object) -> None:
        body = response.body()  # type: ignore[attr-defined]
        weight[response.url] = len(body)  # type: ignore[attr-defined]

    quest.page.on("requestfinished", lambda request: sized(request.response()))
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
    total = sum(weight.values())
    print(f"page weight: {total} bytes in {len(weight)} responses")
    for url, size in sorted(weight.items(), key=lambda item: -item[1]):
        print(f"  {size:>9} {urlsplit(url).path}")
    assert total > 0
