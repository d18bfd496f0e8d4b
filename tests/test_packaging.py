"""Packaging that keeps working: SPDX licence, pinned build backend, what the wheel ships,
no deprecation from our own code, and ``scripts/serve.sh`` installing only on a change."""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
import tomllib
import warnings
import zipfile
from pathlib import Path

import pytest

from tests.service_support import ROOT

PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def _pins() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        name, sep, version = line.partition("==")
        if sep:
            pins[re.sub(r"[-_.]+", "-", name.strip().lower())] = version.strip()
    return pins


def test_licence_is_an_spdx_expression_with_its_file() -> None:
    project = PYPROJECT["project"]
    assert project["license"] == "MIT"
    for name in project["license-files"]:
        assert (ROOT / name).is_file(), name
    assert "MIT License" in (ROOT / "LICENSE").read_text()


def test_build_backend_is_pinned_in_both_places() -> None:
    (requirement,) = PYPROJECT["build-system"]["requires"]
    name, sep, version = requirement.partition("==")
    assert sep, f"{requirement!r} is not pinned"
    assert _pins()[name.lower()] == version


def test_every_dependency_is_pinned() -> None:
    pins = _pins()
    project = PYPROJECT["project"]
    requirements = list(project["dependencies"])
    for extra in project["optional-dependencies"].values():
        requirements += extra
    for req in requirements:
        name = re.sub(r"[-_.]+", "-", re.split(r"[<>=!~\[; ]", req, maxsplit=1)[0].lower())
        assert name in pins, f"{name} is not pinned in constraints.txt"


def test_our_own_deprecations_fail_the_run() -> None:
    # pyproject's filterwarnings turns a DeprecationWarning raised from dualgrasp, service
    # or tests into an error; this module is one of ours.
    with pytest.raises(DeprecationWarning):
        warnings.warn("old", DeprecationWarning, stacklevel=1)


@pytest.mark.slow
@pytest.mark.timeout(900)  # an isolated build (its pip is given 600 s)
def test_the_wheel_builds_without_warnings_and_ships_the_pages(tmp_path: Path) -> None:
    """An isolated build, as a user's pip does it, with the pinned backend (of a copy of
    the sources, so that the build leaves nothing in the work tree)."""
    src = tmp_path / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in ("dualgrasp", "service"):
        shutil.copytree(ROOT / name, src / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src / name)
    run = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-v", "-w", str(tmp_path), str(src)],
        capture_output=True, text=True, timeout=600, check=False,
        env={**os.environ, "PIP_DISABLE_PIP_VERSION_CHECK": "1"},
    )  # fmt: skip
    log = run.stdout + run.stderr
    assert run.returncode == 0, log[-3000:]
    noise = [ln for ln in log.splitlines() if re.search(r"[Dd]eprecat|SetuptoolsWarning", ln)]
    assert noise == [], "\n".join(noise)
    (wheel,) = tmp_path.glob("dualgrasp-*.whl")
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        metadata = next(z.read(n).decode() for n in names if n.endswith(".dist-info/METADATA"))
    for asset in ("index.html", "app.js", "app.css", "favicon.svg"):
        assert f"service/static/{asset}" in names, asset
    assert "dualgrasp/client.py" in names
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    assert "License-Expression: MIT" in metadata


def _fake_venv(root: Path) -> Path:
    """A venv whose python logs its arguments instead of installing or serving."""
    venv = root / "venv"
    (venv / "bin").mkdir(parents=True)
    python = venv / "bin" / "python"
    python.write_text(f'#!/bin/sh\necho "$@" >> "{root}/calls"\n')
    python.chmod(0o755)
    return venv


def _serve(venv: Path) -> list[str]:
    subprocess.run(
        ["bash", str(ROOT / "scripts" / "serve.sh")],
        env={**os.environ, "DUALGRASP_VENV": str(venv)}, check=True, timeout=60,
        capture_output=True,
    )  # fmt: skip
    calls = venv.parent / "calls"
    out = calls.read_text().splitlines()
    calls.unlink()
    return out


def test_serve_installs_only_when_the_dependencies_changed(tmp_path: Path) -> None:
    venv = _fake_venv(tmp_path)
    first = _serve(venv)
    assert first[0].startswith("-m pip install") and first[-1] == "-m service"
    digest = hashlib.sha256(
        (ROOT / "pyproject.toml").read_bytes() + (ROOT / "constraints.txt").read_bytes()
    ).hexdigest()
    assert (venv / ".dualgrasp-deps").read_text().strip() == digest
    assert _serve(venv) == ["-m service"]  # unchanged: straight to the service
    (venv / ".dualgrasp-deps").write_text("an older install\n")
    assert _serve(venv)[0].startswith("-m pip install")


def test_serve_says_what_it_does_and_takes_a_port(tmp_path: Path) -> None:
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    python = venv / "bin" / "python"
    python.write_text(f'#!/bin/sh\necho "port=$DUALGRASP_PORT $*" >> "{tmp_path}/calls"\n')
    python.chmod(0o755)

    def serve(*args: str, **env: str) -> tuple[str, list[str]]:
        run = subprocess.run(
            ["bash", str(ROOT / "scripts" / "serve.sh"), *args],
            env={**{k: v for k, v in os.environ.items() if not k.startswith("DUALGRASP_")},
                 "DUALGRASP_VENV": str(venv), **env},
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert run.returncode == 0, run.stderr
        calls = tmp_path / "calls"
        out = calls.read_text().splitlines()
        calls.unlink()
        return run.stdout, out

    # A venv without the stamp: the install says so before its silent minute.
    stdout, calls = serve()
    assert stdout.splitlines()[0].startswith(f"installing into {venv} (")
    assert "about a minute" in stdout.splitlines()[0]
    assert calls[-1] == "port= -m service"
    assert "serving on http://127.0.0.1:8000/" in stdout
    # Installed: straight to serving, on the port asked for.
    stdout, calls = serve("--port", "8123")
    assert calls == ["port=8123 -m service"]
    assert stdout.startswith("serving on http://127.0.0.1:8123/")
    stdout, calls = serve(DUALGRASP_PORT="8124")
    assert calls == ["port=8124 -m service"] and "http://127.0.0.1:8124/" in stdout
    stdout, calls = serve("--port=8125", DUALGRASP_PORT="8124", DUALGRASP_HOST="192.0.2.7")
    assert calls == ["port=8125 -m service"] and "http://192.0.2.7:8125/" in stdout
    for bad in (["--port"], ["--port", "80a"], ["--verbose"]):
        run = subprocess.run(
            ["bash", str(ROOT / "scripts" / "serve.sh"), *bad],
            env={**os.environ, "DUALGRASP_VENV": str(venv)}, capture_output=True, text=True,
        )  # fmt: skip
        assert run.returncode == 2 and "port" in run.stderr, (bad, run.stderr)
