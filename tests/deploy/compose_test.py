"""deploy/compose.yaml without a container engine: what its services refer
to exists and agrees (mounted files, the build context, the names
Prometheus, Grafana and nginx reach, the ports), and every YAML file of
the repository passes yamllint."""

import os
import subprocess
import unittest

import yaml

import deploy_util as du

DEPLOY = du.source("deploy")
YAMLLINT_CONFIG = du.source("tests", "deploy", "yamllint.yaml")


def load(*parts):
    with open(os.path.join(DEPLOY, *parts)) as f:
        return yaml.safe_load(f)


class ComposeTest(unittest.TestCase):
    def setUp(self):
        self.compose = load("compose.yaml")
        self.services = self.compose["services"]

    def test_two_replicas_built_from_the_dockerfile(self):
        server = self.services["wentwrongd"]
        self.assertEqual(server["deploy"]["replicas"], 2)
        context = os.path.normpath(os.path.join(DEPLOY, server["build"]["context"]))
        self.assertTrue(os.path.isfile(os.path.join(context, "Dockerfile")), context)
        self.assertEqual(set(server["expose"]), {"50051", "8080"})
        # The stop grace outlasts the drain.
        drain = float(server["environment"]["WENTWRONG_DRAIN_TIMEOUT"])
        self.assertGreater(float(server["stop_grace_period"].rstrip("s")), drain + 1)

    def test_mounted_files_exist(self):
        for name, service in self.services.items():
            for volume in service.get("volumes", []):
                source = volume.split(":")[0]
                if source.startswith("."):
                    self.assertTrue(os.path.exists(os.path.join(DEPLOY, source)),
                                    f"{name}: {volume}")

    def test_nginx_renders_the_tested_template_for_the_replicas(self):
        nginx = self.services["nginx"]
        command = " ".join(nginx["command"])
        self.assertIn("/etc/wentwrong/nginx/render.sh", command)
        self.assertIn("./nginx:/etc/wentwrong/nginx:ro", nginx["volumes"])
        self.assertIn("wentwrongd:50051 wentwrongd:8080", command)
        self.assertEqual(nginx["depends_on"]["wentwrongd"]["condition"], "service_healthy")
        self.assertEqual(set(nginx["ports"]), {"50051:50051", "8080:8080"})

    def test_prometheus_scrapes_the_replicas(self):
        config = load("prometheus", "prometheus.yml")
        job = next(j for j in config["scrape_configs"] if j["job_name"] == "wentwrongd")
        sd = job["dns_sd_configs"][0]
        self.assertEqual(sd["names"], ["wentwrongd"])
        self.assertEqual(sd["port"], 8080)
        self.assertIn("./prometheus:/etc/prometheus:ro", self.services["prometheus"]["volumes"])

    def test_grafana_reaches_prometheus_and_loads_the_dashboard(self):
        source = load("grafana", "provisioning", "datasources", "prometheus.yaml")
        self.assertEqual(source["datasources"][0]["url"], "http://prometheus:9090")
        self.assertIn("prometheus", self.services)
        provider = load("grafana", "provisioning", "dashboards", "wentwrong.yaml")
        path = provider["providers"][0]["options"]["path"]
        # {container path: host path} of the bind mounts.
        mounts = {v.split(":")[1]: v.split(":")[0] for v in self.services["grafana"]["volumes"]}
        self.assertIn(path, mounts)
        self.assertTrue(os.path.isfile(os.path.join(DEPLOY, mounts[path], "wentwrongd.json")))


class YamllintTest(unittest.TestCase):
    def yaml_files(self):
        listed = subprocess.run(["git", "ls-files", "*.yaml", "*.yml", ".yamllint"],
                                cwd=du.SOURCE_DIR, capture_output=True, text=True)
        if listed.returncode == 0 and listed.stdout.strip():
            return listed.stdout.split()
        # Not a git checkout: every YAML file under deploy/ and tests/deploy/.
        return [os.path.relpath(os.path.join(d, f), du.SOURCE_DIR)
                for top in ("deploy", os.path.join("tests", "deploy"))
                for d, _, files in os.walk(du.source(top))
                for f in files if f.endswith((".yaml", ".yml"))]

    def lint(self, paths, cwd):
        return subprocess.run(["yamllint", "-c", YAMLLINT_CONFIG, "-s", *paths], cwd=cwd,
                              capture_output=True, text=True, timeout=120)

    def test_every_yaml_file_passes(self):
        files = self.yaml_files()
        self.assertIn("deploy/compose.yaml", files)
        linted = self.lint(files, du.SOURCE_DIR)
        self.assertEqual(linted.returncode, 0, linted.stdout + linted.stderr)

    def test_yamllint_refuses_a_bad_file(self):
        with open(os.path.join(DEPLOY, "compose.yaml")) as f:
            text = f.read().replace("name: wentwrong\n", "name: wentwrong\nname: twice\n")
        linted = subprocess.run(["yamllint", "-c", YAMLLINT_CONFIG, "-s", "-"], input=text,
                                capture_output=True, text=True, timeout=60)
        self.assertNotEqual(linted.returncode, 0)
        self.assertIn("duplication of key", linted.stdout)


if __name__ == "__main__":
    unittest.main()
