"""deploy/nginx: the template renders to a configuration `nginx -t` takes,
and Debian's nginx run with it balances streams over two real wentwrongd
processes (every sample episode identified, both replicas streamed to)."""

import os
import re
import shutil
import subprocess
import tempfile
import unittest

import deploy_util as du

RENDER = du.source("deploy", "nginx", "render.sh")
NGINX = shutil.which("nginx") or "/usr/sbin/nginx"


def render(prefix, grpc_port, http_port, grpc_servers, http_servers):
    return subprocess.run([RENDER, prefix, str(grpc_port), str(http_port),
                           grpc_servers, http_servers],
                          capture_output=True, text=True, timeout=30)


def nginx_command(prefix, *extra):
    return [NGINX, "-e", "stderr", "-p", prefix, "-c",
            os.path.join(prefix, "nginx.conf")] + list(extra)


class NginxConfigTest(unittest.TestCase):
    def setUp(self):
        self.prefix = tempfile.mkdtemp(prefix="wentwrong-nginx-test-")
        self.addCleanup(shutil.rmtree, self.prefix, True)

    def test_rendered_config_passes_nginx_t(self):
        rendered = render(self.prefix, du.free_port(), du.free_port(),
                          "127.0.0.1:50051,127.0.0.1:50052",
                          "127.0.0.1:8080,127.0.0.1:8081")
        self.assertEqual(rendered.returncode, 0, rendered.stderr)
        with open(os.path.join(self.prefix, "nginx.conf")) as f:
            config = f.read()
        self.assertIn("server 127.0.0.1:50051; server 127.0.0.1:50052;", config)
        self.assertIn("grpc_pass grpc://wentwrongd_grpc;", config)
        self.assertNotIn("${NGINX_", config)
        # nginx's own variables are left alone.
        self.assertIn("$proxy_add_x_forwarded_for", config)
        checked = subprocess.run(nginx_command(self.prefix, "-t"),
                                 capture_output=True, text=True, timeout=30)
        self.assertEqual(checked.returncode, 0, checked.stderr)
        self.assertIn("test is successful", checked.stderr)

    def test_nginx_t_refuses_an_upstream_without_servers(self):
        rendered = render(self.prefix, du.free_port(), du.free_port(), "", "")
        self.assertEqual(rendered.returncode, 0, rendered.stderr)
        checked = subprocess.run(nginx_command(self.prefix, "-t"),
                                 capture_output=True, text=True, timeout=30)
        self.assertNotEqual(checked.returncode, 0)
        self.assertIn("no servers are inside upstream", checked.stderr)

    def test_render_wants_five_arguments(self):
        rendered = subprocess.run([RENDER, self.prefix], capture_output=True,
                                  text=True, timeout=30)
        self.assertEqual(rendered.returncode, 2)
        self.assertIn("usage", rendered.stderr)


class NginxBalancingTest(unittest.TestCase):
    def test_streams_go_through_nginx_to_both_replicas(self):
        prefix = tempfile.mkdtemp(prefix="wentwrong-nginx-test-")
        self.addCleanup(shutil.rmtree, prefix, True)
        # Run as root, nginx's workers run as nobody: let them reach tmp/.
        os.chmod(prefix, 0o755)
        with open(os.path.join(du.SAMPLE, "manifest.jsonl")) as f:
            episodes = len([line for line in f if line.strip()])
        with du.Wentwrongd() as a, du.Wentwrongd() as b:
            grpc_port, http_port = du.free_port(), du.free_port()
            rendered = render(prefix, grpc_port, http_port,
                              f"127.0.0.1:{a.grpc_port},127.0.0.1:{b.grpc_port}",
                              f"127.0.0.1:{a.http_port},127.0.0.1:{b.http_port}")
            self.assertEqual(rendered.returncode, 0, rendered.stderr)
            log_path = os.path.join(prefix, "nginx.log")
            with open(log_path, "w") as log:
                nginx = subprocess.Popen(nginx_command(prefix), stdout=log,
                                         stderr=subprocess.STDOUT)
            try:
                self.assertTrue(du.wait_for_port(grpc_port, nginx), du.read(log_path))
                self.assertTrue(du.wait_for_port(http_port, nginx), du.read(log_path))

                replayed = du.replay(grpc_port)
                self.assertEqual(replayed.returncode, 0,
                                 replayed.stdout + replayed.stderr + du.read(log_path))

                # One consensus line per episode ("  consensus  UNB (agrees)").
                verdicts = re.findall(r"^  consensus  [A-Z]+ \(", replayed.stdout, re.M)
                self.assertEqual(len(verdicts), episodes, replayed.stdout)

                # HTTP goes through too: readiness and the JSON API.
                status, body = du.http_get(http_port, "/readyz")
                self.assertEqual((status, body), (200, "ready\n"))
                status, body = du.http_get(http_port, "/v1/models")
                self.assertEqual(status, 200)
                self.assertIn('"default"', body)
                status, body = du.http_get(http_port, "/nginx-healthz")
                self.assertEqual((status, body), (200, "ok\n"))
            finally:
                nginx.terminate()
                nginx.wait(timeout=30)

            identified = [du.metric_sum(r.metrics(), "wentwrong_episodes_total",
                                        outcome="identified") for r in (a, b)]
            self.assertEqual(sum(identified), episodes, identified)
            self.assertGreater(identified[0], 0, identified)
            self.assertGreater(identified[1], 0, identified)
            observations = [du.metric_sum(r.metrics(), "wentwrong_observations_total")
                            for r in (a, b)]
            self.assertGreater(min(observations), 0, observations)
            self.assertEqual(a.stop(), 0, a.log())
            self.assertEqual(b.stop(), 0, b.log())


if __name__ == "__main__":
    unittest.main()
