"""The deployment files agree with each other and with the image (issue 11), offline.

compose.yaml holds the one definition of the settings' defaults: deploy/stack.yaml carries
its `environment:` block verbatim and deploy/k8s/configmap.yaml the same values; both
agree with :class:`service.settings.Settings`. The Kubernetes manifests validate strictly
against a current Kubernetes schema (``kubernetes-validate``), and their probes, ports,
user and grace periods match the image and the service. The running stack is tested in
tests/test_swarm.py.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import kubernetes_validate
import pytest
import yaml

from service.app import create_app
from service.problems import PROBLEM_TYPES
from service.settings import Settings

ROOT = Path(__file__).resolve().parents[1]
K8S = ROOT / "deploy" / "k8s"
#: A current Kubernetes release (the newest schema kubernetes-validate ships).
KUBERNETES_VERSION = kubernetes_validate.latest_version()
_DEFAULT = re.compile(r"^\$\{(?P<var>[A-Z0-9_]+):-(?P<default>[^}]*)\}$")


def load(path: Path) -> Any:
    return yaml.safe_load(path.read_text())


def compose_service() -> dict[str, Any]:
    service: dict[str, Any] = load(ROOT / "compose.yaml")["services"]["dualgrasp"]
    return service


def stack() -> dict[str, Any]:
    doc: dict[str, Any] = load(ROOT / "deploy" / "stack.yaml")
    return doc


def compose_defaults() -> dict[str, str]:
    """Every variable of compose.yaml's environment with its default value."""
    out = {}
    for name, value in compose_service()["environment"].items():
        m = _DEFAULT.match(str(value))
        out[name] = m.group("default") if m else str(value)
    return out


def k8s_documents() -> list[dict[str, Any]]:
    kustomization = load(K8S / "kustomization.yaml")
    docs = []
    for name in kustomization["resources"]:
        docs += [d for d in yaml.safe_load_all((K8S / name).read_text()) if d]
    return docs


def k8s(kind: str) -> dict[str, Any]:
    (doc,) = [d for d in k8s_documents() if d["kind"] == kind]
    return doc


def dockerfile() -> str:
    return (ROOT / "Dockerfile").read_text()


# ------------------------------------------------------------------ one set of defaults


def test_stack_environment_is_compose_environment_verbatim() -> None:
    assert stack()["services"]["dualgrasp"]["environment"] == compose_service()["environment"]


def test_compose_defaults_are_the_service_defaults() -> None:
    defaults = compose_defaults()
    assert Settings.from_env(defaults) == Settings.from_env({})
    # Every setting but the tests-only hook is listed (and nothing else of ours).
    settings = {n for n in Settings().as_env() if n != "DUALGRASP_TEST_HOLD_DIR"}
    assert {n for n in defaults if n.startswith("DUALGRASP_")} == settings
    assert defaults["OPENCV_IO_MAX_IMAGE_PIXELS"] == defaults["DUALGRASP_MAX_PIXELS"]


def test_configmap_holds_the_compose_defaults() -> None:
    data = k8s("ConfigMap")["data"]
    expected = {
        k: v
        for k, v in compose_defaults().items()
        if k not in ("DUALGRASP_WORKERS", "DUALGRASP_API_KEYS")  # from the limit, a Secret
    }
    assert data == expected


# ------------------------------------------------------------------ Kubernetes


def test_kustomization_lists_every_manifest() -> None:
    listed = set(load(K8S / "kustomization.yaml")["resources"])
    assert listed == {p.name for p in K8S.glob("*.yaml")} - {"kustomization.yaml"}


@pytest.mark.parametrize("kind", ["ConfigMap", "Deployment", "Service", "PodDisruptionBudget",
                                  "HorizontalPodAutoscaler"])  # fmt: skip
def test_manifest_is_valid_for_a_current_kubernetes_strictly(kind: str) -> None:
    doc = k8s(kind)
    try:
        kubernetes_validate.validate(doc, KUBERNETES_VERSION, strict=True)
    except kubernetes_validate.ValidationError as exc:
        raise AssertionError(f"{kind}: {exc.message} at {list(exc.path)}") from None


def test_a_planted_mistake_is_caught_by_the_validator() -> None:
    doc = k8s("Deployment")
    doc["spec"]["template"]["spec"]["containers"][0]["readinessProbe"]["httpGet"]["pth"] = "/x"
    with pytest.raises(kubernetes_validate.ValidationError):
        kubernetes_validate.validate(doc, KUBERNETES_VERSION, strict=True)


def test_deployment_agrees_with_the_image_and_the_service() -> None:
    dep = k8s("Deployment")
    pod = dep["spec"]["template"]["spec"]
    (c,) = pod["containers"]
    routes = {getattr(r, "path", "") for r in create_app(Settings(workers=1)).routes}
    port = int(k8s("ConfigMap")["data"]["DUALGRASP_PORT"])
    assert f"EXPOSE {port}" in dockerfile()
    assert c["ports"] == [{"name": "http", "containerPort": port, "protocol": "TCP"}]
    svc = k8s("Service")["spec"]
    assert svc["ports"][0]["targetPort"] == "http"
    assert svc["selector"] == dep["spec"]["selector"]["matchLabels"]
    assert k8s("PodDisruptionBudget")["spec"]["selector"]["matchLabels"] == svc["selector"]
    assert c["livenessProbe"]["httpGet"] == {"path": "/healthz", "port": "http"}
    assert c["startupProbe"]["httpGet"] == {"path": "/healthz", "port": "http"}
    assert c["readinessProbe"]["httpGet"] == {"path": "/readyz", "port": "http"}
    assert {"/healthz", "/readyz", "/metrics"} <= routes
    # The startup probe covers a worker's whole start-up allowance.
    startup = c["startupProbe"]
    grace_start = float(k8s("ConfigMap")["data"]["DUALGRASP_STARTUP_TIMEOUT_S"])
    assert startup["periodSeconds"] * startup["failureThreshold"] >= grace_start
    # The image's fixed uid, non-root, read-only root, nothing to escalate.
    uid = int(re.search(r"ARG UID=(\d+)", dockerfile()).group(1))  # type: ignore[union-attr]
    assert pod["securityContext"]["runAsUser"] == uid and pod["securityContext"]["runAsNonRoot"]
    sc = c["securityContext"]
    assert sc["readOnlyRootFilesystem"] and not sc["allowPrivilegeEscalation"]
    assert sc["capabilities"]["drop"] == ["ALL"]
    assert {"mountPath": "/tmp", "name": "tmp"} in c["volumeMounts"]
    # Workers from the CPU limit; keys from a Secret, optional.
    env = {e["name"]: e for e in c["env"]}
    assert env["DUALGRASP_WORKERS"]["valueFrom"]["resourceFieldRef"]["resource"] == "limits.cpu"
    assert env["DUALGRASP_API_KEYS"]["valueFrom"]["secretKeyRef"]["optional"] is True
    assert c["resources"]["limits"]["cpu"] and c["resources"]["limits"]["memory"]
    # SIGTERM after the preStop pause; then the grace and the server's 1 s margin fit.
    graceful = float(k8s("ConfigMap")["data"]["DUALGRASP_GRACEFUL_TIMEOUT_S"])
    pause = c["lifecycle"]["preStop"]["sleep"]["seconds"]
    assert pod["terminationGracePeriodSeconds"] > pause + graceful + 1
    annotations = dep["spec"]["template"]["metadata"]["annotations"]
    assert annotations["prometheus.io/port"] == str(port)
    assert annotations["prometheus.io/path"] == "/metrics"
    hpa = k8s("HorizontalPodAutoscaler")["spec"]
    assert hpa["scaleTargetRef"]["name"] == dep["metadata"]["name"]


# ------------------------------------------------------------------ Swarm stack, HAProxy


def _seconds(text: str) -> float:
    m = re.fullmatch(r"(\d+(?:\.\d+)?)s", text)
    assert m, text
    return float(m.group(1))


def _healthcheck_url(test: list[str]) -> str:
    m = re.search(r"http://127\.0\.0\.1:%s(/\w+)", " ".join(test))
    assert m, test
    return m.group(1)


def test_every_healthcheck_is_liveness() -> None:
    m = re.search(r"HEALTHCHECK .*?CMD (\[.*?\])\n", dockerfile(), re.S)
    assert m
    image_test = json.loads(m.group(1))
    assert _healthcheck_url(image_test) == "/healthz"
    compose_test = compose_service()["healthcheck"]["test"]
    stack_test = stack()["services"]["dualgrasp"]["healthcheck"]["test"]
    assert compose_test == stack_test == ["CMD", *image_test]


def test_stack_settings() -> None:
    svc = stack()["services"]["dualgrasp"]
    deploy = svc["deploy"]
    graceful = float(compose_defaults()["DUALGRASP_GRACEFUL_TIMEOUT_S"])
    assert _seconds(svc["stop_grace_period"]) > graceful + 1
    assert deploy["endpoint_mode"] == "dnsrr"
    assert deploy["replicas"] == "${DUALGRASP_REPLICAS:-2}"
    assert deploy["resources"]["limits"]["cpus"] and deploy["resources"]["limits"]["memory"]
    assert deploy["update_config"]["order"] == "start-first"
    assert deploy["update_config"]["failure_action"] == "rollback"
    assert "rollback_config" in deploy and deploy["restart_policy"]["condition"] == "any"
    assert svc["read_only"] is True and svc["cap_drop"] == ["ALL"]
    assert svc["user"].split(":")[0] == re.search(r"ARG UID=(\d+)", dockerfile()).group(1)  # type: ignore[union-attr]
    assert {"type": "tmpfs", "target": "/tmp", "tmpfs": {"size": 134217728}} in svc["volumes"]
    lb = stack()["services"]["lb"]
    (port,) = lb["ports"]
    assert port["mode"] == "host" and port["published"] == "${DUALGRASP_PUBLISH_PORT:-8000}"
    assert lb["image"] == "${DUALGRASP_LB_IMAGE:-dualgrasp-lb:latest}"


def test_haproxy_checks_readiness_and_retries_what_a_replica_lost() -> None:
    cfg = (ROOT / "deploy" / "haproxy" / "haproxy.cfg").read_text()
    lines = [line.split("#", 1)[0].strip() for line in cfg.splitlines()]
    lines = [line for line in lines if line]
    assert "option httpchk GET /readyz" in lines
    assert "balance leastconn" in lines
    (template,) = [line for line in lines if line.startswith("server-template")]
    assert template.endswith("tasks.dualgrasp:8000")
    (retry,) = [line.split()[1:] for line in lines if line.startswith("retry-on")]
    assert {"conn-failure", "empty-response", "503"} <= set(retry) and "504" not in retry
    assert "option redispatch 1" in lines and "option http-buffer-request" in lines
    bind = [line for line in lines if line.startswith("bind ")]
    published = stack()["services"]["lb"]["ports"][0]["target"]
    assert bind == [f"bind :{published}", "bind 127.0.0.1:8081"]
    # HAProxy's own 503 (no replica can take work) is a problem document of the service's.
    raw = (ROOT / "deploy" / "haproxy" / "errors" / "503.http").read_bytes()
    head, body = raw.split(b"\r\n\r\n", 1)
    assert head.startswith(b"HTTP/1.1 503") and b"Retry-After: 1" in head
    assert b"Content-Type: application/problem+json" in head
    problem = json.loads(body)
    assert PROBLEM_TYPES[problem["code"]][0] == problem["status"] == 503
    assert int(re.search(rb"Content-Length: (\d+)", head).group(1)) == len(body)  # type: ignore[union-attr]
    # The local backup that answers when no replica can take work says the same.
    assert (ROOT / "deploy" / "haproxy" / "errors" / "503.json").read_bytes() == body
    assert "server refuse 127.0.0.1:8081 backup no-check" in lines


def test_scripts_are_executable_as_the_readme_runs_them() -> None:
    """`scripts/docker-build.sh` was committed without its execute bit (issue 11)."""
    import os
    import subprocess

    scripts = sorted((ROOT / "scripts").glob("*.sh"))
    assert scripts
    for script in scripts:
        assert os.access(script, os.X_OK), f"{script.name} is not executable"
    # The committed mode, which is what a clone gets (when this is a git checkout).
    listed = subprocess.run(
        ["git", "ls-files", "-s", "scripts"], cwd=ROOT, capture_output=True, text=True
    )
    if listed.returncode == 0 and listed.stdout:
        modes = {line.split("\t")[1]: line.split()[0] for line in listed.stdout.splitlines()}
        for script in scripts:
            assert modes[f"scripts/{script.name}"] == "100755", script.name
