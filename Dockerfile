# dualgrasp HTTP service (see docs/deployment.md).
#
#   docker compose up --build                       # python:3.12-slim, pip from the index
#   scripts/docker-build.sh                         # no registry: a debootstrap base and,
#                                                   # if pip cannot reach the index, a wheelhouse
#
# Build arguments:
#   BASE_IMAGE   any image with python3 (>= 3.11) and its venv module; used by both stages.
#   WHEELHOUSE   empty (default): pip installs from the package index. Non-empty: pip installs
#                only from the wheels in ./wheelhouse/ of the build context (no index).
#   MAX_PIXELS   default pixel limit, baked into DUALGRASP_MAX_PIXELS and
#                OPENCV_IO_MAX_IMAGE_PIXELS so that the two always agree.
# Dependency versions are pinned by constraints.txt, the same lock file CI installs from.

ARG BASE_IMAGE=python:3.12-slim

FROM ${BASE_IMAGE} AS build
ARG WHEELHOUSE=
# Lets tests find (and remove) the untagged images this stage leaves behind.
LABEL dualgrasp.stage=build
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONDONTWRITEBYTECODE=1
WORKDIR /src

# Dependencies first, in their own layer: it is rebuilt only when the pins change.
# `wheelhouse*` matches nothing in a plain checkout (the COPY still succeeds because
# the other sources exist); when present, its wheels land in /src/deps next to the pins.
COPY pyproject.toml constraints.txt wheelhouse* /src/deps/
RUN set -eu; \
    if [ -n "$WHEELHOUSE" ]; then set -- --no-index --find-links /src/deps; fi; \
    python3 -m venv /opt/venv; \
    python3 -c 'import tomllib; p = tomllib.load(open("/src/deps/pyproject.toml", "rb"))["project"]; print("\n".join(p["dependencies"] + p["optional-dependencies"]["service"]))' \
      > /src/requirements.txt; \
    /opt/venv/bin/pip install --quiet "$@" -c /src/deps/constraints.txt -r /src/requirements.txt

COPY pyproject.toml README.md LICENSE /src/
COPY dualgrasp /src/dualgrasp
COPY service /src/service
# The package itself (no deps: they are all above), then everything the final image does not
# run: the installers and the test suites that some wheels ship.
RUN set -eu; \
    if [ -n "$WHEELHOUSE" ]; then set -- --no-index --find-links /src/deps; fi; \
    /opt/venv/bin/pip install --quiet "$@" --no-deps -c /src/deps/constraints.txt /src; \
    /opt/venv/bin/pip uninstall --quiet --yes pip setuptools wheel 2>/dev/null || true; \
    find /opt/venv/lib -path '*/site-packages/*' -type d -name tests -prune -exec rm -rf {} +; \
    /opt/venv/bin/python -c 'import dualgrasp, service, cv2, numpy, fastapi, uvicorn'
# Names this build's leftover stage image (the legacy builder keeps it, untagged), so a
# test on a shared engine removes its own and nobody else's; last, so the cache above holds.
ARG BUILD_ID=
LABEL dualgrasp.build-id=${BUILD_ID}


FROM ${BASE_IMAGE}
ARG MAX_PIXELS=40000000
ARG UID=10001

# A fixed uid/gid, so file ownership on mounted volumes and runAsUser policies are predictable.
RUN groupadd --system --gid "$UID" dualgrasp \
 && useradd --system --uid "$UID" --gid "$UID" --no-create-home \
      --home-dir /nonexistent --shell /usr/sbin/nologin dualgrasp

COPY --from=build /opt/venv /opt/venv

# OpenCV reads OPENCV_IO_MAX_IMAGE_PIXELS once, at its first decode: it must be in the
# environment before the process starts. Keep it equal to DUALGRASP_MAX_PIXELS when you
# override one (compose.yaml does it with one YAML anchor).
# The root filesystem may be read-only: no bytecode writes (pip compiled it at install).
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    DUALGRASP_HOST=0.0.0.0 \
    DUALGRASP_PORT=8000 \
    DUALGRASP_MAX_PIXELS=${MAX_PIXELS} \
    OPENCV_IO_MAX_IMAGE_PIXELS=${MAX_PIXELS}

USER ${UID}:${UID}
WORKDIR /tmp
EXPOSE 8000

# Liveness, not readiness: /healthz (the process serves and its worker pool is alive). An
# orchestrator restarts a task whose healthcheck fails (Swarm does), so /readyz, which is
# 503 while the queue is full, would kill a replica for being busy; it is for balancers.
# No curl in the image: its own Python asks on loopback; urlopen raises on any non-2xx,
# so the exit status is the verdict.
HEALTHCHECK --interval=5s --timeout=3s --start-period=30s --retries=3 \
  CMD ["/opt/venv/bin/python", "-c", "import os, urllib.request as r; r.urlopen('http://127.0.0.1:%s/healthz' % os.environ.get('DUALGRASP_PORT', '8000'), timeout=2)"]

# Exec form: the server is PID 1 and receives SIGTERM itself (graceful shutdown, exit 0).
CMD ["/opt/venv/bin/python", "-m", "service"]
