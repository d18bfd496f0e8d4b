# The service's settings: compose.yaml's defaults (tests/test_deploy.py compares them).
# DUALGRASP_WORKERS is not here: the Deployment derives it from the CPU limit; the API keys
# come from the Secret `dualgrasp-api-keys` (see deployment.yaml), never from here.
apiVersion: v1
kind: ConfigMap
metadata:
  name: dualgrasp-settings
  labels:
    app.kubernetes.io/name: dualgrasp
data:
  DUALGRASP_HOST: "0.0.0.0"
  DUALGRASP_PORT: "8000"
  DUALGRASP_QUEUE_SIZE: "64"
  DUALGRASP_TIMEOUT_S: "5.0"
  DUALGRASP_MAX_BODY_BYTES: "20971520"
  # OpenCV's decoder limit must be the same number.
  DUALGRASP_MAX_PIXELS: "40000000"
  DUALGRASP_MAX_DECODED_BYTES: "160000000"
  OPENCV_IO_MAX_IMAGE_PIXELS: "40000000"
  DUALGRASP_MAX_BOUNDARY_POINTS: "100000"
  DUALGRASP_LOG_LEVEL: "info"
  # Below terminationGracePeriodSeconds minus the preStop pause (deployment.yaml).
  DUALGRASP_GRACEFUL_TIMEOUT_S: "8.0"
  DUALGRASP_STARTUP_TIMEOUT_S: "60.0"
  DUALGRASP_MAX_INFLIGHT_BYTES: "268435456"
  # Named calibrations: mount a ConfigMap of NAME.json files and point this at it.
  DUALGRASP_CALIBRATION_DIR: ""
  # Browser origins allowed to call the API from another origin (CORS); empty = none.
  DUALGRASP_CORS_ORIGINS: ""
  # Body and header deadlines (s; body 0 = 2 s per MiB, at least 10 s), keep-alive idle
  # limit, and the time new requests are still answered 503 after SIGTERM.
  DUALGRASP_BODY_TIMEOUT_S: "0.0"
  DUALGRASP_HEADER_TIMEOUT_S: "10.0"
  DUALGRASP_KEEPALIVE_TIMEOUT_S: "5.0"
  DUALGRASP_DRAIN_S: "1.0"
