"""deploy/k8s: kubectl kustomize renders the base and the example overlay,
and the rendered manifests pass the structural checks of k8s_check.py
(probes, non-root, read-only root, grace above the drain, selectors, the
autoscaler's custom metric served by the adapter rule). The checks are
also shown to catch each fault they look for."""

import copy
import re
import subprocess
import unittest

import yaml

import deploy_util as du
import k8s_check

BASE = du.source("deploy", "k8s", "base")
OVERLAY = du.source("deploy", "k8s", "overlays", "example")
ADAPTER = du.source("deploy", "k8s", "prometheus-adapter", "config.yaml")


def render(path):
    rendered = subprocess.run(["kubectl", "kustomize", path], capture_output=True,
                              text=True, timeout=60)
    if rendered.returncode != 0:
        raise AssertionError(f"kubectl kustomize {path}: {rendered.stderr}")
    return list(yaml.safe_load_all(rendered.stdout))


def wentwrongd_flags():
    usage = subprocess.run([du.binary("wentwrongd"), "--help"], capture_output=True,
                           text=True, timeout=30, env=du.clean_env()).stdout
    return set(re.findall(r"^  --([a-z0-9-]+) ", usage, re.M))


def find(documents, kind):
    return next(d for d in documents if d["kind"] == kind)


class KustomizeTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.flags = wentwrongd_flags()
        cls.base = render(BASE)
        cls.overlay = render(OVERLAY)

    def test_flags_were_read(self):
        self.assertIn("drain-timeout", self.flags)

    def test_base_passes(self):
        kinds = sorted(d["kind"] for d in self.base)
        self.assertEqual(kinds, ["Deployment", "HorizontalPodAutoscaler", "PodDisruptionBudget",
                                 "Service", "Service", "ServiceMonitor"])
        self.assertEqual(k8s_check.check(self.base, self.flags), [])

    def test_overlay_passes_and_changes_what_it_says(self):
        self.assertEqual(k8s_check.check(self.overlay, self.flags), [])
        self.assertTrue(all(d["metadata"].get("namespace") == "robots"
                            for d in self.overlay if d["kind"] != "Namespace"))
        pod = find(self.overlay, "Deployment")["spec"]["template"]["spec"]
        container = pod["containers"][0]
        self.assertEqual(container["image"], "registry.example.com/wentwrong/wentwrongd:1.0.0")
        env = {e["name"]: e["value"] for e in container["env"]}
        self.assertEqual(env["WENTWRONG_DRAIN_TIMEOUT"], "60")
        # Variables the overlay does not name are kept from the base.
        self.assertEqual(env["WENTWRONG_IDLE_TIMEOUT"], "60")
        self.assertGreater(pod["terminationGracePeriodSeconds"], 60)

    def test_adapter_serves_the_autoscalers_custom_metric(self):
        with open(ADAPTER) as f:
            served = k8s_check.adapter_metrics(yaml.safe_load(f))
        for documents in (self.base, self.overlay):
            hpa = find(documents, "HorizontalPodAutoscaler")
            for metric in hpa["spec"]["metrics"]:
                if metric["type"] == "Pods":
                    self.assertIn(metric["pods"]["metric"]["name"], served)

    def broken(self, change):
        documents = copy.deepcopy(self.base)
        change({d["kind"] + ("-headless" if d["metadata"]["name"].endswith("headless") else ""): d
                for d in documents})
        return " | ".join(k8s_check.check(documents, self.flags))

    def test_checks_catch_each_fault(self):
        def container(docs):
            return docs["Deployment"]["spec"]["template"]["spec"]["containers"][0]

        faults = {
            "readOnlyRootFilesystem": lambda d: container(d)["securityContext"].pop(
                "readOnlyRootFilesystem"),
            "runAsNonRoot": lambda d: d["Deployment"]["spec"]["template"]["spec"][
                "securityContext"].update(runAsNonRoot=False),
            "terminationGracePeriodSeconds": lambda d: d["Deployment"]["spec"]["template"][
                "spec"].update(terminationGracePeriodSeconds=30),
            "readinessProbe": lambda d: container(d)["readinessProbe"]["httpGet"].update(
                path="/healthz"),
            "livenessProbe": lambda d: container(d)["livenessProbe"]["httpGet"].update(
                port=50051),
            "names no wentwrongd flag": lambda d: container(d)["env"].append(
                {"name": "WENTWRONG_NO_SUCH_FLAG", "value": "1"}),
            "selector does not match": lambda d: d["Service"]["spec"]["selector"].update(
                {"app.kubernetes.io/name": "other"}),
            "selects 2 Services": lambda d: d["Service-headless"]["metadata"]["labels"].update(
                {"wentwrong/scrape": "true"}),
            "scaleTargetRef": lambda d: d["HorizontalPodAutoscaler"]["spec"][
                "scaleTargetRef"].update(name="other"),
            "resources.limits.memory": lambda d: container(d)["resources"].pop("limits"),
            "enableServiceLinks": lambda d: d["Deployment"]["spec"]["template"]["spec"].pop(
                "enableServiceLinks"),
        }
        for expected, change in faults.items():
            with self.subTest(fault=expected):
                self.assertIn(expected, self.broken(change))


if __name__ == "__main__":
    unittest.main()
