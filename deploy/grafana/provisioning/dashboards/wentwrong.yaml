# Loads the dashboards of deploy/grafana/dashboards/ (mounted at
# /var/lib/grafana/dashboards by deploy/compose.yaml) into the folder
# "wentwrong".
apiVersion: 1
providers:
  - name: wentwrong
    folder: wentwrong
    type: file
    disableDeletion: true
    allowUiUpdates: false
    updateIntervalSeconds: 30
    options:
      path: /var/lib/grafana/dashboards
