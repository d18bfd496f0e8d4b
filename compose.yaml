# dualgrasp service: `docker compose up --build` (or `docker-compose up --build`) in a clone.
# Every DUALGRASP_ setting is listed with its default; override one in the shell or in a
# `.env` file beside this file (DUALGRASP_WORKERS=4), or edit the value here. See
# docs/deployment.md. deploy/stack.yaml (Swarm) carries the same `environment:` block and
# deploy/k8s/configmap.yaml the same defaults: tests/test_deploy.py fails when they drift.
services:
  dualgrasp:
    build:
      context: .
      args:
        # Machines without a registry build a local base: scripts/docker-build.sh.
        BASE_IMAGE: ${DUALGRASP_BASE_IMAGE:-python:3.12-slim}
        WHEELHOUSE: ${DUALGRASP_WHEELHOUSE:-}
    image: ${DUALGRASP_IMAGE:-dualgrasp:latest}
    ports:
      # ADDRESS:HOST_PORT or HOST_PORT on the host -> 8000 in the container. Loopback only
      # by default; to open it to the network, DUALGRASP_PUBLISH=8000 (every interface) or
      # DUALGRASP_PUBLISH=192.0.2.10:8000, ideally with DUALGRASP_API_KEYS set.
      - "${DUALGRASP_PUBLISH:-127.0.0.1:8000}:8000"
    environment:
      # Where the server listens inside the container: keep these two as they are (the
      # port mapping above and the healthcheck assume 8000 on every interface).
      DUALGRASP_HOST: "0.0.0.0"
      DUALGRASP_PORT: "8000"
      # Worker processes; 0 = one per CPU the container may use (cpuset / --cpus).
      DUALGRASP_WORKERS: ${DUALGRASP_WORKERS:-0}
      # Requests that may wait for a free worker; beyond that, 503 with Retry-After.
      DUALGRASP_QUEUE_SIZE: ${DUALGRASP_QUEUE_SIZE:-64}
      # Time limit of one computation (s): 504 and the worker is replaced.
      DUALGRASP_TIMEOUT_S: ${DUALGRASP_TIMEOUT_S:-5.0}
      # Largest request body (bytes, 20 MiB).
      DUALGRASP_MAX_BODY_BYTES: ${DUALGRASP_MAX_BODY_BYTES:-20971520}
      # Largest image (width x height, px). OpenCV's own decoder limit must be the same
      # number: the alias below copies it.
      DUALGRASP_MAX_PIXELS: &max_pixels ${DUALGRASP_MAX_PIXELS:-40000000}
      # Largest decoded image (bytes: pixels x channels x bytes per channel), from the header.
      DUALGRASP_MAX_DECODED_BYTES: ${DUALGRASP_MAX_DECODED_BYTES:-160000000}
      OPENCV_IO_MAX_IMAGE_PIXELS: *max_pixels
      DUALGRASP_MAX_BOUNDARY_POINTS: ${DUALGRASP_MAX_BOUNDARY_POINTS:-100000}
      # Comma-separated bearer keys for /v1/* (health and metrics stay open); empty = no
      # authentication. Example, better kept in `.env` than in this file:
      #   DUALGRASP_API_KEYS=cell-7-4f9c2e,cell-8-b31d07
      DUALGRASP_API_KEYS: ${DUALGRASP_API_KEYS:-}
      DUALGRASP_LOG_LEVEL: ${DUALGRASP_LOG_LEVEL:-info}
      # On SIGTERM, in-flight requests get this long to finish (s). Keep it below
      # stop_grace_period, after which Docker sends SIGKILL.
      DUALGRASP_GRACEFUL_TIMEOUT_S: ${DUALGRASP_GRACEFUL_TIMEOUT_S:-8.0}
      # How long a new worker may take to import the library and report ready (s).
      DUALGRASP_STARTUP_TIMEOUT_S: ${DUALGRASP_STARTUP_TIMEOUT_S:-60.0}
      # Named calibrations (calibration=NAME reads NAME.json, again whenever it changes);
      # empty = none. Mount the cell's directory, e.g. with
      #   volumes: ["./calibrations:/calibrations:ro"]  and  DUALGRASP_CALIBRATION_DIR=/calibrations
      DUALGRASP_CALIBRATION_DIR: ${DUALGRASP_CALIBRATION_DIR:-}
      # Request-body bytes held at once (received so far; 256 MiB); beyond, 503 uploads_full.
      DUALGRASP_MAX_INFLIGHT_BYTES: ${DUALGRASP_MAX_INFLIGHT_BYTES:-268435456}
      # Browser origins whose pages may call the API from another origin (CORS),
      # comma-separated (https://hmi.example:8443) or * ; empty = none.
      DUALGRASP_CORS_ORIGINS: ${DUALGRASP_CORS_ORIGINS:-}
      # A request body must arrive within this (s); 0 = 2 s per MiB, at least 10 s.
      DUALGRASP_BODY_TIMEOUT_S: ${DUALGRASP_BODY_TIMEOUT_S:-0.0}
      # A request's headers must arrive within this (s) of connecting (slow clients cut).
      DUALGRASP_HEADER_TIMEOUT_S: ${DUALGRASP_HEADER_TIMEOUT_S:-10.0}
      # An idle keep-alive connection is closed after this (s).
      DUALGRASP_KEEPALIVE_TIMEOUT_S: ${DUALGRASP_KEEPALIVE_TIMEOUT_S:-5.0}
      # On SIGTERM, new requests are still answered (503 shutting_down) for this (s).
      DUALGRASP_DRAIN_S: ${DUALGRASP_DRAIN_S:-1.0}
    stop_grace_period: 20s
    restart: unless-stopped
    read_only: true
    tmpfs:
      # Uploads that spool to disk; memory-backed, counted against the container's memory.
      - /tmp:size=128m,mode=1777
    healthcheck:
      # Liveness (/healthz), never readiness: a busy replica is not a dead one.
      test: ["CMD", "/opt/venv/bin/python", "-c", "import os, urllib.request as r; r.urlopen('http://127.0.0.1:%s/healthz' % os.environ.get('DUALGRASP_PORT', '8000'), timeout=2)"]
      interval: 5s
      timeout: 3s
      retries: 3
      start_period: 30s
    logging:
      driver: json-file
      options:
        max-size: 10m
        max-file: "3"
