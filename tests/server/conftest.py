from __future__ import annotations

import pytest

from study.sansio.codec import Codec
from study.sansio.session import SessionContext
from tests.server.helpers import context


@pytest.fixture(scope="module")
def ctx() -> SessionContext:
    return context(trials_per_block=2)


@pytest.fixture(scope="module")
def codec() -> Codec:
    return Codec(rays=360, range_m=6.0)
