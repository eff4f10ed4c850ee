# Grafana's data source for deploy/compose.yaml: the compose Prometheus.
# The dashboard (dashboards/wentwrongd.json) refers to it by its uid.
apiVersion: 1
datasources:
  - name: Prometheus
    uid: prometheus
    type: prometheus
    access: proxy
    url: http://prometheus:9090
    isDefault: true
    jsonData:
      timeInterval: 5s
