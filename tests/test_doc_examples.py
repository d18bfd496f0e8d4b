"""Every shell and Python example of the README and ``docs/`` runs, against a live service.

The fenced blocks whose info string is ``sh``, ``bash``, ``shell`` or ``python`` are taken
from each page in order and run one by one, in a scratch directory holding a copy of
``examples/`` (as the repository's root holds it), against a service this module starts
(one worker) with ``DUALGRASP_CALIBRATION_DIR`` holding ``cell-3.json``, the calibration
of ``examples/board.png``. ``http://127.0.0.1:8000`` (or ``localhost:8000``) in a block
is that service's address; ``dualgrasp`` is the CLI of this environment. A block fails
the test when it exits non-zero (shell blocks under ``bash -e -o pipefail``, so any
failing command counts, and ``curl`` with ``--fail-with-body``, so an error answer does)
or raises.

A block not meant to run says so in its info string: ```` ```sh no-run ````
(``docs/testing.md``). Only those that need Docker, a cluster or a fresh machine do; the
last test here keeps that set small and named.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

import dualgrasp
from tests.service_support import ROOT, LiveServer, start_server

DOCS = ROOT / "docs"
PAGES = [
    ROOT / "README.md",
    *sorted(p for p in DOCS.glob("*.md") if not p.name.startswith("incoming-")),
]
SHELL = {"sh", "bash", "shell"}
PYTHON = {"python", "py"}
NO_RUN = "no-run"
BLOCK_TIMEOUT_S = 120.0
CURL_FAILS = 'curl() { command curl --fail-with-body "$@"; }\n'
#: What a no-run block may be about: what needs Docker, a cluster or a fresh machine.
NO_RUN_REASONS = re.compile(r"\b(docker|kubectl|scripts/serve\.sh|scripts/test\.sh|pytest)\b")


@dataclass(frozen=True)
class Block:
    page: Path
    line: int  # 1-based line of the opening fence
    lang: str
    flags: tuple[str, ...]
    code: str

    @property
    def name(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def blocks(page: Path) -> list[Block]:
    """The fenced blocks of a page, with their language and flags (the info string's words)."""
    out: list[Block] = []
    lines = page.read_text().splitlines()
    i = 0
    while i < len(lines):
        m = re.match(r"^(`{3,})(.*)$", lines[i])
        if not m:
            i += 1
            continue
        fence, info = m.group(1), m.group(2).split()
        start = i
        i += 1
        body: list[str] = []
        while i < len(lines) and not lines[i].startswith(fence):
            body.append(lines[i])
            i += 1
        i += 1
        lang = info[0] if info else ""
        out.append(Block(page, start + 1, lang, tuple(info[1:]), "\n".join(body) + "\n"))
    return out


ALL = [b for page in PAGES for b in blocks(page)]
RUNNABLE = [b for b in ALL if (b.lang in SHELL | PYTHON) and NO_RUN not in b.flags]


@pytest.fixture(scope="module")
def calibration_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("calibrations")
    board = (ROOT / "examples" / "board.png").read_bytes()
    calibration = dualgrasp.calibrate_chessboard(board, inner_corners=(9, 6), square_mm=25.0)
    (d / "cell-3.json").write_text(json.dumps(calibration))
    return d


@pytest.fixture(scope="module")
def server(calibration_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    live = start_server(
        {"DUALGRASP_CALIBRATION_DIR": str(calibration_dir)}, tmp_path_factory.mktemp("logs")
    )
    yield live
    live.stop()


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("docs-examples")
    shutil.copytree(ROOT / "examples", d / "examples")
    return d


def _address(code: str, server: LiveServer) -> str:
    return re.sub(r"(http://)?(127\.0\.0\.1|localhost):8000", server.url, code)


@pytest.mark.parametrize("block", RUNNABLE, ids=lambda b: b.name)
def test_example_runs(
    block: Block, server: LiveServer, workdir: Path, calibration_dir: Path
) -> None:
    env = {
        **{k: v for k, v in os.environ.items() if not k.startswith("DUALGRASP_")},
        "DUALGRASP_CALIBRATION_DIR": str(calibration_dir),
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
        "PYTHONPATH": str(ROOT),
    }
    code = _address(block.code, server)
    if block.lang in SHELL:
        # curl -s exits 0 on a 4xx; here an error answer fails the block, body shown.
        argv = ["bash", "-e", "-o", "pipefail", "-c", CURL_FAILS + code]
    else:
        argv = [sys.executable, "-c", code]
    done = subprocess.run(
        argv, cwd=workdir, env=env, capture_output=True, text=True, timeout=BLOCK_TIMEOUT_S
    )
    assert done.returncode == 0, (
        f"{block.name} ({block.lang}) exited {done.returncode}\n--- code\n{code}"
        f"--- stdout\n{done.stdout[-3000:]}\n--- stderr\n{done.stderr[-3000:]}"
    )


def test_the_runner_sees_a_failing_block(tmp_path: Path, server: LiveServer) -> None:
    # The extraction itself: flags, languages and bodies, on a page made up here.
    page = tmp_path / "p.md"
    page.write_text("x\n```sh\nfalse\n```\n```sh no-run\ndocker ps\n```\n```text\nout\n```\n")
    found = blocks(page)
    assert [(b.lang, b.flags, b.code, b.line) for b in found] == [
        ("sh", (), "false\n", 2),
        ("sh", ("no-run",), "docker ps\n", 5),
        ("text", (), "out\n", 8),
    ]
    assert subprocess.run(["bash", "-e", "-o", "pipefail", "-c", "false | cat"]).returncode != 0
    # An error answer fails a shell block, though curl -s alone would exit 0.
    bad = f"curl -s -F image=@{ROOT / 'pyproject.toml'} {server.url}/v1/grasp\n"
    done = subprocess.run(["bash", "-e", "-c", CURL_FAILS + bad], capture_output=True, text=True)
    assert done.returncode != 0 and "unsupported_image" in done.stdout


def test_there_are_examples_and_few_are_skipped() -> None:
    assert len(RUNNABLE) >= 10
    pages = {b.page.name for b in RUNNABLE}
    assert {"README.md", "api.md", "calibration.md", "scenes.md", "library.md"} <= pages
    skipped = [b for b in ALL if NO_RUN in b.flags]
    assert len(skipped) <= 10, [b.name for b in skipped]
    for b in skipped:  # each for a reason the convention names
        assert NO_RUN_REASONS.search(b.code), f"{b.name} is marked {NO_RUN} without a reason"
