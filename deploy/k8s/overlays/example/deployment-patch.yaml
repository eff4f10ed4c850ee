# Bigger pods for a fleet: more sessions each, more CPU, a longer drain
# (and so a longer grace period: it must stay above the drain).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: wentwrongd
spec:
  template:
    spec:
      terminationGracePeriodSeconds: 75
      containers:
        - name: wentwrongd
          env:
            - name: WENTWRONG_DRAIN_TIMEOUT
              value: "60"
            - name: WENTWRONG_MAX_SESSIONS
              value: "4000"
            - name: WENTWRONG_THREADS
              value: "4"
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
            limits:
              memory: 4Gi
