# Alerts on wentwrongd, for deploy/compose.yaml's Prometheus (and any other
# that scrapes the job "wentwrongd"). Checked by `promtool check rules`.
groups:
  - name: wentwrongd
    rules:
      - alert: WentwrongdDown
        expr: up{job="wentwrongd"} == 0
        for: 1m
        labels:
          severity: page
        annotations:
          summary: "wentwrongd {{ $labels.instance }} does not answer /metrics"
      - alert: WentwrongdStreamErrors
        expr: >
          sum by (instance) (rate(wentwrong_stream_errors_total{code!="CANCELLED"}[5m]))
          > 0.1
        for: 5m
        labels:
          severity: ticket
        annotations:
          summary: "wentwrongd {{ $labels.instance }} ends streams with errors"
      - alert: WentwrongdModelReloadFailed
        expr: increase(wentwrong_model_reloads_total{result="failed"}[15m]) > 0
        labels:
          severity: ticket
        annotations:
          summary: "wentwrongd {{ $labels.instance }} failed to reload its models"
      - alert: WentwrongdSlowSteps
        expr: >
          histogram_quantile(0.99,
            sum by (instance, engine, le) (rate(wentwrong_step_latency_seconds_bucket[5m])))
          > 0.05
        for: 10m
        labels:
          severity: ticket
        annotations:
          summary: "{{ $labels.engine }} on {{ $labels.instance }}: p99 step above 50 ms"
