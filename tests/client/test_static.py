"""How the participant page's files are served: hashed vendored files cached for good and
sent compressed, the page and the app's own files revalidated on every load."""

from __future__ import annotations

import asyncio
import gzip
import re
from collections.abc import Awaitable, Callable
from pathlib import Path

import pytest
from aiohttp import web
from aiohttp.test_utils import TestClient, TestServer

from study.client import CLIENT_PATH, IMMUTABLE, STATIC_DIR, add_client_routes, vendor_names

pytestmark = pytest.mark.network
VENDOR = STATIC_DIR / "vendor"


def run(scenario: Callable[[TestClient], Awaitable[None]], static_dir: Path = STATIC_DIR) -> None:
    async def main() -> None:
        app = web.Application()
        add_client_routes(app, static_dir)
        async with TestClient(TestServer(app, host="127.0.0.1", port=0)) as client:
            await scenario(client)

    asyncio.run(main())


def test_the_page_names_every_vendored_folder_by_its_content_hash() -> None:
    names = vendor_names(STATIC_DIR)
    assert set(names) == {"three", "fonts"}
    assert all(re.fullmatch(rf"{plain}-[0-9a-f]{{12}}", hashed) for plain, hashed in names.items())

    async def scenario(client: TestClient) -> None:
        response = await client.get(CLIENT_PATH)
        assert response.status == 200
        assert response.headers["Cache-Control"] == "no-cache"
        html = await response.text()
        assert f"/client/vendor/{names['three']}/three.module.js" in html
        assert f"/client/vendor/{names['fonts']}/" in html
        assert "/client/vendor/three/" not in html and "/client/vendor/fonts/" not in html

    run(scenario)


def test_a_hashed_vendored_script_is_sent_compressed_and_cached_for_a_year() -> None:
    three = vendor_names(STATIC_DIR)["three"]

    async def scenario(client: TestClient) -> None:
        url = f"/client/vendor/{three}/three.core.js"
        response = await client.get(url, headers={"Accept-Encoding": "gzip"}, auto_decompress=False)
        assert response.status == 200
        assert response.headers["Cache-Control"] == IMMUTABLE
        assert response.headers["Content-Encoding"] == "gzip"
        assert "javascript" in response.headers["Content-Type"]
        body = await response.read()
        original = (VENDOR / "three" / "three.core.js").read_bytes()
        assert gzip.decompress(body) == original
        assert len(body) < len(original) / 4
        # a client without gzip gets the file itself
        plain = await client.get(url, headers={"Accept-Encoding": "identity"})
        assert "Content-Encoding" not in plain.headers
        assert await plain.read() == original
        font = await client.get(
            f"/client/vendor/{vendor_names(STATIC_DIR)['fonts']}/inter-latin-400-normal.woff2"
        )
        assert font.status == 200 and font.headers["Cache-Control"] == IMMUTABLE

    run(scenario)


def test_the_page_and_the_app_files_are_revalidated_and_unchanged_ones_answered_304() -> None:
    async def scenario(client: TestClient) -> None:
        for url in (
            CLIENT_PATH,
            "/client/js/app.js",
            "/client/client.css",
            "/client/vendor/three/three.module.js",
        ):
            first = await client.get(url)
            assert first.status == 200, url
            assert first.headers["Cache-Control"] == "no-cache", url
            again = await client.get(url, headers={"If-None-Match": first.headers["ETag"]})
            assert again.status == 304, url

    run(scenario)


def test_a_stale_hash_or_a_name_outside_the_folder_is_not_found(tmp_path: Path) -> None:
    async def scenario(client: TestClient) -> None:
        for url in (
            "/client/vendor/three-000000000000/three.module.js",
            f"/client/vendor/{vendor_names(STATIC_DIR)['three']}/three.core.js.gz",
            f"/client/vendor/{vendor_names(STATIC_DIR)['three']}/..%2F..%2Findex.html",
        ):
            response = await client.get(url)
            assert response.status == 404, url

    run(scenario)


def test_the_hash_follows_the_content(tmp_path: Path) -> None:
    (tmp_path / "vendor" / "lib").mkdir(parents=True)
    (tmp_path / "vendor" / "lib" / "a.js").write_text("export const a = 1;\n")
    before = vendor_names(tmp_path)["lib"]
    (tmp_path / "vendor" / "lib" / "a.js.gz").write_bytes(gzip.compress(b"x"))
    assert vendor_names(tmp_path)["lib"] == before  # the compressed copy is not content
    (tmp_path / "vendor" / "lib" / "a.js").write_text("export const a = 2;\n")
    assert vendor_names(tmp_path)["lib"] != before


def test_the_app_files_are_sent_compressed_and_still_revalidated() -> None:
    async def scenario(client: TestClient) -> None:
        for url, file in (
            ("/client/js/world.js", "js/world.js"),
            ("/client/client.css", "client.css"),
        ):
            original = (STATIC_DIR / file).read_bytes()
            packed = await client.get(
                url, headers={"Accept-Encoding": "gzip"}, auto_decompress=False
            )
            assert packed.status == 200, url
            assert packed.headers["Content-Encoding"] == "gzip", url
            assert packed.headers["Cache-Control"] == "no-cache", url
            body = await packed.read()
            assert gzip.decompress(body) == original and len(body) < len(original) / 2, url
            plain = await client.get(url, headers={"Accept-Encoding": "identity"})
            assert "Content-Encoding" not in plain.headers and await plain.read() == original
            assert plain.headers["ETag"] == packed.headers["ETag"]
        module = await client.get("/client/js/app.js")
        assert module.headers["Content-Type"].startswith("text/javascript")  # an ES module needs it
        for url in (
            "/client/js/../__init__.py",
            "/client/js/nothing.js",
            "/client/js/package.json",
        ):
            assert (await client.get(url)).status == 404, url

    run(scenario)
