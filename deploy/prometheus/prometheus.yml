# Prometheus for deploy/compose.yaml: scrapes every wentwrongd replica.
# The replicas are found by the compose service's DNS name, which resolves
# to every replica, so `docker compose up --scale wentwrongd=N` needs no
# change here. Checked by `promtool check config` (tests/deploy).
global:
  scrape_interval: 5s
  scrape_timeout: 4s
  evaluation_interval: 15s

rule_files:
  - rules.yml

scrape_configs:
  - job_name: wentwrongd
    metrics_path: /metrics
    dns_sd_configs:
      - names: [wentwrongd]
        type: A
        port: 8080
        refresh_interval: 15s
  - job_name: prometheus
    static_configs:
      - targets: ["localhost:9090"]
