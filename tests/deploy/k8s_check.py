"""Structural checks of rendered Kubernetes manifests (what `kubectl
kustomize deploy/k8s/...` prints), offline: no cluster, no schema download.

check(documents, flags) returns the list of problems found, each naming the
object and field; an empty list means the manifests pass. `flags` are
wentwrongd's flag names, to check the WENTWRONG_* variables against.
"""

import re

API_VERSIONS = {
    "Deployment": "apps/v1",
    "Service": "v1",
    "HorizontalPodAutoscaler": "autoscaling/v2",
    "PodDisruptionBudget": "policy/v1",
    "ServiceMonitor": "monitoring.coreos.com/v1",
    "Namespace": "v1",
}
NAME = re.compile(r"^[a-z0-9]([-a-z0-9]*[a-z0-9])?$")
DRAIN_DEFAULT_S = 30  # wentwrongd's --drain-timeout default (docs/service.md)
GRPC_GRACE_S = 1      # gRPC's shutdown grace after the drain


def _get(obj, *path, default=None):
    for key in path:
        if not isinstance(obj, dict) or key not in obj:
            return default
        obj = obj[key]
    return obj


def _matches(selector, labels):
    return bool(selector) and all(labels.get(k) == v for k, v in selector.items())


def _seconds(value):
    return float(str(value).rstrip("s"))


def _check_pod(where, deployment, flags, problems):
    spec = _get(deployment, "spec", "template", "spec", default={})
    pod_security = spec.get("securityContext", {})
    containers = spec.get("containers", [])
    if not containers:
        problems.append(f"{where}: no containers")
    if spec.get("enableServiceLinks") is not False:
        problems.append(f"{where}: enableServiceLinks must be false "
                        "(service variables would clash with WENTWRONG_*)")
    for c in containers:
        cw = f"{where} container {c.get('name')}"
        security = c.get("securityContext", {})
        non_root = security.get("runAsNonRoot", pod_security.get("runAsNonRoot"))
        user = security.get("runAsUser", pod_security.get("runAsUser"))
        if non_root is not True:
            problems.append(f"{cw}: runAsNonRoot must be true")
        if user is None or int(user) == 0:
            problems.append(f"{cw}: runAsUser must be a non-zero uid")
        if security.get("readOnlyRootFilesystem") is not True:
            problems.append(f"{cw}: readOnlyRootFilesystem must be true")
        if security.get("allowPrivilegeEscalation") is not False:
            problems.append(f"{cw}: allowPrivilegeEscalation must be false")
        if "ALL" not in _get(security, "capabilities", "drop", default=[]):
            problems.append(f"{cw}: capabilities must drop ALL")
        if not c.get("image"):
            problems.append(f"{cw}: no image")
        resources = c.get("resources", {})
        for kind, key in (("requests", "cpu"), ("requests", "memory"), ("limits", "memory")):
            if not _get(resources, kind, key):
                problems.append(f"{cw}: resources.{kind}.{key} missing")
        ports = {p.get("name"): p.get("containerPort") for p in c.get("ports", [])}
        if (ports.get("grpc") != 50051 or ports.get("http") != 8080
                or ports.get("health") != 8081):
            problems.append(f"{cw}: ports must be grpc 50051, http 8080 and health 8081, "
                            f"got {ports}")
        env = {e.get("name"): e.get("value") for e in c.get("env", [])}
        # The probes on the port of --health-address, whose workers clients
        # of the http port cannot hold.
        if not str(env.get("WENTWRONG_HEALTH_ADDRESS", "")).endswith(":8081"):
            problems.append(f"{cw}: WENTWRONG_HEALTH_ADDRESS must serve the probes on 8081")
        for probe, path in (("readinessProbe", "/readyz"), ("livenessProbe", "/healthz")):
            get = _get(c, probe, "httpGet", default={})
            port = get.get("port")
            port = ports.get(port, port)
            if get.get("path") != path or port != 8081:
                problems.append(f"{cw}: {probe} must GET {path} on 8081, got {get}")
        for name in env:
            if name.startswith("WENTWRONG_"):
                flag = name[len("WENTWRONG_"):].lower().replace("_", "-")
                if flags is not None and flag not in flags:
                    problems.append(f"{cw}: {name} names no wentwrongd flag")
        drain = _seconds(env.get("WENTWRONG_DRAIN_TIMEOUT", DRAIN_DEFAULT_S))
        for arg in c.get("args", []):
            if arg.startswith("--drain-timeout="):
                drain = _seconds(arg.split("=", 1)[1])
        pre_stop = 0.0
        command = _get(c, "lifecycle", "preStop", "exec", "command", default=[])
        if len(command) == 2 and command[0] == "sleep":
            pre_stop = _seconds(command[1])
        elif command:
            problems.append(f"{cw}: preStop must be [sleep, N], got {command}")
        grace = spec.get("terminationGracePeriodSeconds", 30)
        if grace <= pre_stop + drain + GRPC_GRACE_S:
            problems.append(
                f"{where}: terminationGracePeriodSeconds {grace} must exceed the "
                f"preStop pause {pre_stop:g} + the drain {drain:g} + {GRPC_GRACE_S} s")


def check(documents, flags=None):
    problems = []
    docs = [d for d in documents if d]
    by_kind = {}
    for d in docs:
        kind, name = d.get("kind"), _get(d, "metadata", "name")
        where = f"{kind}/{name}"
        if kind not in API_VERSIONS:
            problems.append(f"{where}: unexpected kind")
            continue
        if d.get("apiVersion") != API_VERSIONS[kind]:
            problems.append(f"{where}: apiVersion {d.get('apiVersion')}, want {API_VERSIONS[kind]}")
        if not name or not NAME.match(name):
            problems.append(f"{where}: metadata.name is not a DNS label")
        by_kind.setdefault(kind, []).append(d)

    namespaces = {_get(d, "metadata", "namespace") for d in docs if d.get("kind") != "Namespace"}
    if len(namespaces) != 1:
        problems.append(f"objects in several namespaces: {sorted(map(str, namespaces))}")
    declared = {_get(d, "metadata", "name") for d in by_kind.get("Namespace", [])}
    if declared and not namespaces <= declared:
        problems.append(f"namespaces {sorted(map(str, namespaces))} not all declared: {sorted(declared)}")

    deployments = by_kind.get("Deployment", [])
    if len(deployments) != 1:
        problems.append(f"want one Deployment, got {len(deployments)}")
        return problems
    deployment = deployments[0]
    dname = deployment["metadata"]["name"]
    where = f"Deployment/{dname}"
    pod_labels = _get(deployment, "spec", "template", "metadata", "labels", default={})
    selector = _get(deployment, "spec", "selector", "matchLabels", default={})
    if not _matches(selector, pod_labels):
        problems.append(f"{where}: selector {selector} does not match the pod labels {pod_labels}")
    _check_pod(where, deployment, flags, problems)
    container_ports = {p["name"] for c in _get(deployment, "spec", "template", "spec",
                                               "containers", default=[])
                       for p in c.get("ports", []) if "name" in p}

    services = by_kind.get("Service", [])
    headless = [s for s in services if _get(s, "spec", "clusterIP") == "None"]
    cluster_ip = [s for s in services if _get(s, "spec", "clusterIP") != "None"
                  and _get(s, "spec", "type", default="ClusterIP") == "ClusterIP"]
    if len(headless) != 1 or len(cluster_ip) != 1:
        problems.append(f"want one headless and one ClusterIP Service, got "
                        f"{len(headless)} and {len(cluster_ip)}")
    for s in services:
        sw = f"Service/{s['metadata']['name']}"
        if not _matches(_get(s, "spec", "selector", default={}), pod_labels):
            problems.append(f"{sw}: selector does not match the pod labels")
        ports = _get(s, "spec", "ports", default=[])
        if not any(p.get("name") == "grpc" and p.get("port") == 50051 for p in ports):
            problems.append(f"{sw}: no port grpc 50051")
        for p in ports:
            if p.get("targetPort") not in container_ports:
                problems.append(f"{sw}: targetPort {p.get('targetPort')} names no container port")

    hpas = by_kind.get("HorizontalPodAutoscaler", [])
    if len(hpas) != 1:
        problems.append(f"want one HorizontalPodAutoscaler, got {len(hpas)}")
    for h in hpas:
        hw = f"HorizontalPodAutoscaler/{h['metadata']['name']}"
        target = _get(h, "spec", "scaleTargetRef", default={})
        if target.get("kind") != "Deployment" or target.get("name") != dname:
            problems.append(f"{hw}: scaleTargetRef {target} is not {where}")
        low, high = _get(h, "spec", "minReplicas", default=1), _get(h, "spec", "maxReplicas", default=0)
        if not 2 <= low <= high:
            problems.append(f"{hw}: want 2 <= minReplicas <= maxReplicas, got {low}, {high}")
        metrics = _get(h, "spec", "metrics", default=[])
        if not any(_get(m, "resource", "name") == "cpu" for m in metrics if m.get("type") == "Resource"):
            problems.append(f"{hw}: no CPU metric")
        if not any(_get(m, "pods", "metric", "name") == "wentwrong_active_sessions"
                   for m in metrics if m.get("type") == "Pods"):
            problems.append(f"{hw}: no Pods metric wentwrong_active_sessions")

    pdbs = by_kind.get("PodDisruptionBudget", [])
    if len(pdbs) != 1:
        problems.append(f"want one PodDisruptionBudget, got {len(pdbs)}")
    for p in pdbs:
        if not _matches(_get(p, "spec", "selector", "matchLabels", default={}), pod_labels):
            problems.append(f"PodDisruptionBudget/{p['metadata']['name']}: selector does not match the pods")

    monitors = by_kind.get("ServiceMonitor", [])
    if len(monitors) != 1:
        problems.append(f"want one ServiceMonitor, got {len(monitors)}")
    for m in monitors:
        mw = f"ServiceMonitor/{m['metadata']['name']}"
        chosen = [s for s in services if _matches(_get(m, "spec", "selector", "matchLabels", default={}),
                                                  _get(s, "metadata", "labels", default={}))]
        if len(chosen) != 1:
            problems.append(f"{mw}: selects {len(chosen)} Services, want exactly one "
                            "(pods would be scraped twice)")
            continue
        port_names = {p.get("name"): p.get("targetPort") for p in _get(chosen[0], "spec", "ports", default=[])}
        for e in _get(m, "spec", "endpoints", default=[]):
            if port_names.get(e.get("port")) != "http" or e.get("path", "/metrics") != "/metrics":
                problems.append(f"{mw}: endpoint {e} is not /metrics on the http port")
    return problems


def adapter_metrics(config):
    """The custom metric names a Prometheus adapter configuration serves."""
    names = []
    for rule in config.get("rules", []):
        series = re.match(r"\s*([a-zA-Z_:][a-zA-Z0-9_:]*)", rule.get("seriesQuery", ""))
        name = _get(rule, "name", "as") or (series.group(1) if series else None)
        resources = _get(rule, "resources", "overrides", default={})
        if name and {"namespace", "pod"} <= set(resources):
            names.append(name)
    return names
