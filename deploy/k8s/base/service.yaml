# One virtual address for every pod: each new connection goes to a pod,
# and every stream on it to that pod. Fine for clients that open a channel
# per robot; the metrics are scraped through it (servicemonitor.yaml).
apiVersion: v1
kind: Service
metadata:
  name: wentwrongd
  labels:
    app.kubernetes.io/name: wentwrongd
    app.kubernetes.io/part-of: wentwrong
    wentwrong/scrape: "true"
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: wentwrongd
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: kubernetes.io/h2c
    - name: http
      port: 8080
      targetPort: http
