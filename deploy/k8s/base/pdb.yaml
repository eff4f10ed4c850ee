# A node drain takes one pod at a time, which drains its streams first.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: wentwrongd
  labels:
    app.kubernetes.io/name: wentwrongd
    app.kubernetes.io/part-of: wentwrong
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: wentwrongd
