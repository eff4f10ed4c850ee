"""deploy/prometheus and deploy/grafana: promtool takes the Prometheus
configuration and rules, and every metric a Grafana panel or an alert
queries is one a running wentwrongd serves (after a replay that gives the
histograms, identifications, detections, refusals and stream errors their
series)."""

import json
import re
import subprocess
import unittest

import yaml

import deploy_util as du

DASHBOARD = du.source("deploy", "grafana", "dashboards", "wentwrongd.json")
DATASOURCES = du.source("deploy", "grafana", "provisioning", "datasources", "prometheus.yaml")
PROMETHEUS = du.source("deploy", "prometheus", "prometheus.yml")
RULES = du.source("deploy", "prometheus", "rules.yml")
METRIC = re.compile(r"\bwentwrong_[a-z0-9_]+")


def dashboard():
    with open(DASHBOARD) as f:
        return json.load(f)


def panel_exprs(board):
    """{panel title: [expr, ...]} of every panel, rows' panels included."""
    exprs = {}
    for panel in board["panels"] + [p for row in board["panels"] for p in row.get("panels", [])]:
        exprs.setdefault(panel["title"], []).extend(
            t["expr"] for t in panel.get("targets", []) if "expr" in t)
    return exprs


def rule_exprs():
    with open(RULES) as f:
        rules = yaml.safe_load(f)
    return {r["alert"]: r["expr"] for g in rules["groups"] for r in g["rules"]}


class PromtoolTest(unittest.TestCase):
    def test_config_passes_promtool(self):
        checked = subprocess.run(["promtool", "check", "config", PROMETHEUS],
                                 capture_output=True, text=True, timeout=60)
        self.assertEqual(checked.returncode, 0, checked.stdout + checked.stderr)
        self.assertIn("1 rule files found", checked.stdout)

    def test_rules_pass_promtool(self):
        checked = subprocess.run(["promtool", "check", "rules", RULES],
                                 capture_output=True, text=True, timeout=60)
        self.assertEqual(checked.returncode, 0, checked.stdout + checked.stderr)

    def test_promtool_refuses_a_bad_expression(self):
        # The check can fail: the same rules with a broken expression.
        with open(RULES) as f:
            broken = f.read().replace("up{job=\"wentwrongd\"} == 0", "up{job= == 0")
        checked = subprocess.run(["promtool", "check", "rules"], input=broken,
                                 capture_output=True, text=True, timeout=60)
        self.assertNotEqual(checked.returncode, 0)


class DashboardTest(unittest.TestCase):
    def test_panels_the_issue_asks_for(self):
        exprs = panel_exprs(dashboard())
        wanted = {
            "wentwrong_observations_total": "observations/s",
            "wentwrong_active_sessions": "active sessions",
            "wentwrong_step_latency_seconds_bucket": "step latency quantiles",
            "wentwrong_identification_latency_seconds_bucket": "identification latency",
            "wentwrong_identifications_total": "causes over time",
            "wentwrong_stream_errors_total": "errors by code",
            "wentwrong_requests_refused_total": "refusals by code",
            "wentwrong_model_info": "model versions",
        }
        queried = {m for e in sum(exprs.values(), []) for m in METRIC.findall(e)}
        for metric, what in wanted.items():
            self.assertIn(metric, queried, what)
        every = " ".join(sum(exprs.values(), []))
        self.assertIn("by (engine, le)", every)
        self.assertIn("by (engine, cause)", every)
        self.assertIn("by (code)", every)
        self.assertIn("histogram_quantile(0.99", every)

    def test_panels_use_the_provisioned_data_source(self):
        with open(DATASOURCES) as f:
            uids = {d["uid"] for d in yaml.safe_load(f)["datasources"]}
        for panel in dashboard()["panels"]:
            self.assertIn(panel["datasource"]["uid"], uids, panel["title"])
            for target in panel["targets"]:
                self.assertIn(target["datasource"]["uid"], uids, panel["title"])

    def queries(self):
        queries = {f"panel {title!r}": exprs for title, exprs in panel_exprs(dashboard()).items()}
        queries.update({f"alert {name}": [expr] for name, expr in rule_exprs().items()})
        self.assertGreater(len(queries), 8)
        return queries

    def test_every_queried_metric_is_served_before_any_traffic(self):
        # A quiet server: every series a panel or an alert reads exists, at
        # zero, so a panel shows 0 rather than "no data".
        with du.Wentwrongd() as server:
            samples = du.parse_metrics(server.metrics())
        served = {name for name, _, _ in samples}
        for where, exprs in self.queries().items():
            for expr in exprs:
                for metric in METRIC.findall(expr):
                    self.assertIn(metric, served, f"{where}: {expr}")
        series = {}
        for name, labels, value in samples:
            series.setdefault(name, []).append((labels, value))
        codes = {l["code"]: v for l, v in series["wentwrong_requests_refused_total"]}
        self.assertEqual(codes.get("INVALID_ARGUMENT"), 0.0)
        self.assertEqual(codes.get("RESOURCE_EXHAUSTED"), 0.0)
        self.assertNotIn("OK", codes)
        errors = {l["code"] for l, _ in series["wentwrong_stream_errors_total"]}
        self.assertIn("UNAVAILABLE", errors)
        sources = {l["source"] for l, _ in series["wentwrong_detections_total"]}
        self.assertEqual(sources, {"nominal_model", "expectation", "robot"})
        # Every engine of the shipped set and the vote, by every class.
        engines = {l["engine"] for l, _ in series["wentwrong_model_info"]}
        self.assertGreaterEqual(len(engines), 4)
        voted = {(l["engine"], l["cause"], l["trigger"])
                 for l, v in series["wentwrong_identifications_total"] if v == 0}
        for engine in engines | {"vote"}:
            for cause in ("SAFE", "UNKNOWN"):
                for trigger in ("detection", "end"):
                    self.assertIn((engine, cause, trigger), voted)
        latency = {l["engine"] for l, _ in series["wentwrong_step_latency_seconds_bucket"]}
        self.assertEqual(latency, engines)

    def test_every_queried_metric_is_served(self):
        # --max-steps 360: the two longest sample episodes get refusals;
        # an unknown model set ends a stream with NOT_FOUND.
        with du.Wentwrongd("--max-steps", "360") as server:
            replayed = du.replay(server.grpc_port)
            self.assertEqual(replayed.returncode, 1, replayed.stderr)  # requests refused
            unknown = du.replay(server.grpc_port, "--model-set", "no-such-set", du.SAMPLE)
            self.assertNotEqual(unknown.returncode, 0)
            served = {name for name, _, _ in du.parse_metrics(server.metrics())}
        for where, exprs in self.queries().items():
            for expr in exprs:
                for metric in METRIC.findall(expr):
                    self.assertIn(metric, served, f"{where}: {expr}")


if __name__ == "__main__":
    unittest.main()
