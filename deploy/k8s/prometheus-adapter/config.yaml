# The Prometheus adapter's rule (its --config file, or the "rules" of its
# Helm chart's values) that serves wentwrong_active_sessions per pod to the
# custom metrics API, for the HorizontalPodAutoscaler of base/hpa.yaml.
# The ServiceMonitor's scrapes carry the namespace and pod labels.
rules:
  - seriesQuery: 'wentwrong_active_sessions{namespace!="",pod!=""}'
    resources:
      overrides:
        namespace:
          resource: namespace
        pod:
          resource: pod
    name:
      matches: "^wentwrong_active_sessions$"
      as: "wentwrong_active_sessions"
    metricsQuery: 'sum(<<.Series>>{<<.LabelMatchers>>}) by (<<.GroupBy>>)'
