"""The study's pairing token: kept beside the certificate, owner-only, reused, rotated on demand."""

from __future__ import annotations

import argparse
import stat
from pathlib import Path

import pytest

from study.serve_cli import pairing_token
from study.server.errors import ServeError
from study.server.pairing import kept_token, token_path


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_the_token_is_kept_owner_only_and_reused_on_every_start(tmp_path: Path) -> None:
    first = kept_token(tmp_path / "certs", "day1")
    assert first.created and first.path == tmp_path / "certs" / "day1.token"
    assert mode(first.path) == 0o600 and len(first.token) == 16
    again = kept_token(tmp_path / "certs", "day1")
    assert (again.token, again.created) == (first.token, False)  # a restart: same token
    other = kept_token(tmp_path / "certs", "pilot")
    assert other.token != first.token  # each study its own
    rotated = kept_token(tmp_path / "certs", "day1", rotate=True)
    assert rotated.created and rotated.token != first.token
    assert kept_token(tmp_path / "certs", "day1").token == rotated.token


def test_a_kept_token_others_can_read_is_made_owner_only(tmp_path: Path) -> None:
    path = token_path(tmp_path, "day1")
    path.write_text("q7T2xS0v5Jw9pLmR\n")
    path.chmod(0o644)
    assert kept_token(tmp_path, "day1").token == "q7T2xS0v5Jw9pLmR"
    assert mode(path) == 0o600


def test_a_damaged_token_file_is_refused_naming_it_and_the_way_out(tmp_path: Path) -> None:
    token_path(tmp_path, "day1").write_text("abc\n")
    with pytest.raises(ServeError, match=r"day1\.token .*--new-token"):
        kept_token(tmp_path, "day1")


def args(**given: object) -> argparse.Namespace:
    return argparse.Namespace(**{"token": None, "new_token": False, "cert_dir": None, **given})


def test_serve_refuses_a_short_token_with_the_reason(tmp_path: Path) -> None:
    with pytest.raises(ServeError, match=r"--token has 9 characters; .* at least 12"):
        pairing_token(args(token="cli-token", cert_dir=tmp_path), "day1")
    with pytest.raises(ServeError, match="exclude each other"):
        pairing_token(args(token="a-long-enough-token", new_token=True), "day1")
    given = pairing_token(args(token="a-long-enough-token", cert_dir=tmp_path), "day1")
    assert (given.token, given.path) == ("a-long-enough-token", None)
    assert not token_path(tmp_path, "day1").exists()  # --token keeps nothing
    kept = pairing_token(args(cert_dir=tmp_path), "day1")
    assert kept.path == token_path(tmp_path, "day1") and kept.created
    assert pairing_token(args(cert_dir=tmp_path), "day1").token == kept.token
    assert pairing_token(args(cert_dir=tmp_path, new_token=True), "day1").token != kept.token
