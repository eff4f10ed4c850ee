apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: wentwrongd
spec:
  minReplicas: 3
  maxReplicas: 30
