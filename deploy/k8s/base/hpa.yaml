# More pods when the CPU is busy or when the pods hold many sessions on
# average. wentwrong_active_sessions reaches the autoscaler through the
# Prometheus adapter (deploy/k8s/prometheus-adapter/config.yaml).
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: wentwrongd
  labels:
    app.kubernetes.io/name: wentwrongd
    app.kubernetes.io/part-of: wentwrong
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: wentwrongd
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
    - type: Pods
      pods:
        metric:
          name: wentwrong_active_sessions
        target:
          type: AverageValue
          averageValue: "200"
  behavior:
    # Sessions stay on their pod: scale down slowly, one pod at a time,
    # so that each drains its streams before the next goes.
    scaleDown:
      stabilizationWindowSeconds: 300
      policies:
        - type: Pods
          value: 1
          periodSeconds: 60
