"""The test-only holding job (``service/_testhold.py``): it announces itself, holds
until released, and ends on its own after ``_MAX_HOLD_S`` when never released."""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

import pytest

from service import _testhold
from service._testhold import hold, hold_path


def test_a_hold_announces_itself_and_ends_when_released(tmp_path: Path) -> None:
    path = str(tmp_path / "tok")
    out: list[bytes] = []
    worker = threading.Thread(target=lambda: out.append(hold(path)))
    worker.start()
    deadline = time.monotonic() + 10
    held = Path(path + ".held")
    # (The file is created, then its pid written: wait for both.)
    while not (held.exists() and held.read_text()) and time.monotonic() < deadline:
        time.sleep(0.005)
    assert held.read_text() == str(os.getpid())
    time.sleep(0.2)
    assert worker.is_alive() and not out  # held: not released yet
    Path(path + ".release").touch()
    worker.join(10)
    assert not worker.is_alive()
    assert json.loads(out[0]) == {"held": "tok", "pid": os.getpid()}


def test_a_hold_never_released_ends_after_its_cap(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A clock that moves a second at each look: the hold ends at ``_MAX_HOLD_S`` = 300 s,
    not before, and not much after."""
    now = [1000.0]

    def tick() -> float:
        now[0] += 1.0
        return now[0]

    monkeypatch.setattr(_testhold.time, "monotonic", tick)
    monkeypatch.setattr(_testhold.time, "sleep", lambda s: None)
    hold(str(tmp_path / "never"))
    assert 300.0 <= now[0] - 1000.0 <= 302.0


@pytest.mark.parametrize("token", ["", "../x", "a/b", "x" * 65, "a b", "a\x00"])
def test_a_token_that_is_no_file_name_holds_nothing(token: str) -> None:
    assert hold_path("/tmp", token) is None


def test_a_sane_token_is_a_file_in_the_folder() -> None:
    assert hold_path("/tmp/holds", "ok_1-A") == os.path.join("/tmp/holds", "ok_1-A")
