# Every ready pod's address in DNS, for client-side balancing: a gRPC
# channel to dns:///wentwrongd-headless:50051 with the round_robin policy
# spreads its streams over every pod (docs/deployment.md).
apiVersion: v1
kind: Service
metadata:
  name: wentwrongd-headless
  labels:
    app.kubernetes.io/name: wentwrongd
    app.kubernetes.io/part-of: wentwrong
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: wentwrongd
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: kubernetes.io/h2c
