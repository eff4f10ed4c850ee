# wentwrongd with two replicas behind nginx, Prometheus scraping both and
# Grafana showing them (docs/deployment.md):
#   docker compose -f deploy/compose.yaml up --build
#   gRPC   localhost:50051  (nginx, a replica per stream in turn)
#   HTTP   localhost:8080   (nginx: dashboard, /v1 JSON, /readyz)
#   Prometheus localhost:9090, Grafana localhost:3000 (dashboard "wentwrongd")
# More replicas: `--scale wentwrongd=N`, then `docker compose restart nginx`
# (nginx resolves the replicas when it starts; Prometheus finds them itself).
name: wentwrong

services:
  wentwrongd:
    build:
      context: ..
    image: wentwrongd:local
    deploy:
      replicas: 2
    environment:
      # Any flag as WENTWRONG_<FLAG> (deploy/container/entrypoint.sh).
      WENTWRONG_DRAIN_TIMEOUT: "30"
      WENTWRONG_IDLE_TIMEOUT: "60"
      WENTWRONG_MAX_SESSIONS: "1000"
      # The episode store's default SQLite file (docs/store.md), one per
      # replica on its tmpfs below; replicas that should share one store
      # set WENTWRONG_STORE=postgresql://... instead.
      WENTWRONG_STATE_DIR: /var/lib/wentwrong
    # Longer than the drain, so that running streams finish on a stop.
    stop_grace_period: 40s
    # wentwrongd writes only its state folder.
    read_only: true
    tmpfs:
      - /var/lib/wentwrong:uid=65532,gid=65532,mode=0700
    restart: unless-stopped
    expose:
      - "50051"
      - "8080"

  nginx:
    image: nginx:stable-bookworm
    # The same template and script the tests run with Debian's nginx.
    command:
      - sh
      - -c
      - >-
        /etc/wentwrong/nginx/render.sh /var/cache/nginx/wentwrong 50051 8080
        wentwrongd:50051 wentwrongd:8080
        && cd /var/cache/nginx/wentwrong
        && exec nginx -e stderr -p . -c nginx.conf
    volumes:
      - ./nginx:/etc/wentwrong/nginx:ro
    ports:
      - "50051:50051"
      - "8080:8080"
    depends_on:
      wentwrongd:
        condition: service_healthy
    restart: unless-stopped

  prometheus:
    image: prom/prometheus:v2.53.0
    command:
      - --config.file=/etc/prometheus/prometheus.yml
      - --storage.tsdb.retention.time=7d
    volumes:
      - ./prometheus:/etc/prometheus:ro
    ports:
      - "9090:9090"
    depends_on:
      - wentwrongd
    restart: unless-stopped

  grafana:
    image: grafana/grafana-oss:10.4.2
    environment:
      GF_AUTH_ANONYMOUS_ENABLED: "true"
      GF_AUTH_ANONYMOUS_ORG_ROLE: Viewer
      GF_DASHBOARDS_DEFAULT_HOME_DASHBOARD_PATH: /var/lib/grafana/dashboards/wentwrongd.json
    volumes:
      - ./grafana/provisioning:/etc/grafana/provisioning:ro
      - ./grafana/dashboards:/var/lib/grafana/dashboards:ro
    ports:
      - "3000:3000"
    depends_on:
      - prometheus
    restart: unless-stopped
