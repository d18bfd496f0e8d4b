# dualgrasp on Docker Swarm: replicas behind HAProxy (docs/deployment.md, "Swarm").
#
#   DUALGRASP_IMAGE=dualgrasp:latest docker stack deploy -c deploy/stack.yaml dualgrasp
#
# Read from the environment at deploy time: DUALGRASP_IMAGE, DUALGRASP_LB_IMAGE
# (dualgrasp-lb:latest, built by scripts/docker-build.sh), DUALGRASP_REPLICAS (2),
# DUALGRASP_PUBLISH_PORT (8000, the balancer's port on the node: host mode, because the
# routing mesh needs IPVS and can neither see readiness nor retry), DUALGRASP_CPUS (1.0)
# and DUALGRASP_MEMORY (1G) per replica, and every DUALGRASP_ setting below.
#
# The `environment:` block is compose.yaml's, verbatim (tests/test_deploy.py compares them).
version: "3.8"

services:
  dualgrasp:
    image: ${DUALGRASP_IMAGE:-dualgrasp:latest}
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
    # Above DUALGRASP_GRACEFUL_TIMEOUT_S (+1 s for the server's own margin): a stopping
    # replica answers its queue at once and finishes what runs before any SIGKILL.
    stop_grace_period: 20s
    read_only: true
    user: "10001:10001"
    cap_drop: [ALL]
    volumes:
      # Uploads that spool to disk; memory-backed, counted against the replica's memory.
      - type: tmpfs
        target: /tmp
        tmpfs:
          size: 134217728
    healthcheck:
      # Liveness: Swarm restarts a task whose healthcheck fails, so never /readyz here (a
      # busy replica would be killed for its load); /readyz is the balancer's.
      test: ["CMD", "/opt/venv/bin/python", "-c", "import os, urllib.request as r; r.urlopen('http://127.0.0.1:%s/healthz' % os.environ.get('DUALGRASP_PORT', '8000'), timeout=2)"]
      interval: 5s
      timeout: 3s
      retries: 3
      start_period: 30s
    networks: [backend]
    deploy:
      replicas: ${DUALGRASP_REPLICAS:-2}
      # No virtual IP: the balancer resolves tasks.dualgrasp to every replica and checks each.
      endpoint_mode: dnsrr
      resources:
        # DUALGRASP_WORKERS=0 follows the CPU limit (the CFS quota): 1 CPU -> 1 worker.
        limits:
          cpus: "${DUALGRASP_CPUS:-1.0}"
          memory: ${DUALGRASP_MEMORY:-1G}
        reservations:
          cpus: "0.25"
          memory: 256M
      restart_policy:
        condition: any
        delay: 1s
        window: 30s
      update_config:
        # One replica at a time, the new one healthy before the old one stops.
        parallelism: 1
        order: start-first
        delay: 2s
        monitor: 15s
        failure_action: rollback
        max_failure_ratio: 0
      rollback_config:
        parallelism: 1
        order: start-first
        delay: 2s
        monitor: 15s
        failure_action: pause
    logging:
      driver: json-file
      options:
        max-size: 10m
        max-file: "3"

  lb:
    image: ${DUALGRASP_LB_IMAGE:-dualgrasp-lb:latest}
    ports:
      - target: 8080
        published: ${DUALGRASP_PUBLISH_PORT:-8000}
        protocol: tcp
        mode: host
    read_only: true
    cap_drop: [ALL]
    networks: [backend]
    stop_grace_period: 10s
    deploy:
      replicas: 1
      resources:
        limits:
          cpus: "0.5"
          memory: 256M
      restart_policy:
        condition: any
        delay: 1s
      update_config:
        # Host-mode port: the old task must free it before the new one binds it.
        order: stop-first
    logging:
      driver: json-file
      options:
        max-size: 10m
        max-file: "3"

networks:
  backend:
    driver: overlay
