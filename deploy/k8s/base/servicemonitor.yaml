# Prometheus operator: scrape /metrics of every pod behind the ClusterIP
# Service (not the headless one too, which would count every pod twice).
apiVersion: monitoring.coreos.com/v1
kind: ServiceMonitor
metadata:
  name: wentwrongd
  labels:
    app.kubernetes.io/name: wentwrongd
    app.kubernetes.io/part-of: wentwrong
spec:
  selector:
    matchLabels:
      app.kubernetes.io/name: wentwrongd
      wentwrong/scrape: "true"
  endpoints:
    - port: http
      path: /metrics
      interval: 15s
