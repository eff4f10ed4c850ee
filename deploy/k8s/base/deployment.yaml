# The wentwrongd pods. Sessions live in one pod for the life of their stream
# and share nothing with other pods, so any pod takes any new stream
# (docs/deployment.md, "Scaling").
apiVersion: apps/v1
kind: Deployment
metadata:
  name: wentwrongd
  labels:
    app.kubernetes.io/name: wentwrongd
    app.kubernetes.io/part-of: wentwrong
spec:
  # The autoscaler (hpa.yaml) sets the count between its bounds.
  replicas: 2
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: wentwrongd
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 1
      maxUnavailable: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: wentwrongd
        app.kubernetes.io/part-of: wentwrong
    spec:
      # Longer than the preStop pause (5 s), the drain (--drain-timeout 30 s)
      # and gRPC's one-second grace after it, so that running streams end
      # on their own before the kubelet kills the process.
      terminationGracePeriodSeconds: 45
      # No <SERVICE>_PORT variables: WENTWRONG_* variables are flags.
      enableServiceLinks: false
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 65532
        runAsGroup: 65532
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: wentwrongd
          image: wentwrongd:latest
          imagePullPolicy: IfNotPresent
          env:
            # Flags as variables (deploy/container/entrypoint.sh).
            - name: WENTWRONG_DRAIN_TIMEOUT
              value: "30"
            - name: WENTWRONG_IDLE_TIMEOUT
              value: "60"
            - name: WENTWRONG_MAX_SESSIONS
              value: "1000"
            - name: WENTWRONG_THREADS
              value: "2"
            # The probes' own port and workers: they answer however
            # clients use the workers of the http port.
            - name: WENTWRONG_HEALTH_ADDRESS
              value: "0.0.0.0:8081"
            # The episode store (docs/store.md): the default SQLite file
            # on the pod's own volume below, lost with the pod; a fleet's
            # replicas share one with WENTWRONG_STORE=postgresql://...
            - name: WENTWRONG_STATE_DIR
              value: "/var/lib/wentwrong"
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: http
              containerPort: 8080
              protocol: TCP
            - name: health
              containerPort: 8081
              protocol: TCP
          # Ready when the default model set is loaded and not draining:
          # a draining pod leaves the Services' endpoints at once.
          readinessProbe:
            httpGet:
              path: /readyz
              port: health
            periodSeconds: 5
            timeoutSeconds: 2
            failureThreshold: 2
          livenessProbe:
            httpGet:
              path: /healthz
              port: health
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          startupProbe:
            httpGet:
              path: /healthz
              port: health
            periodSeconds: 2
            failureThreshold: 30
          lifecycle:
            # Time for the endpoint controllers and clients to see the pod
            # go before SIGTERM starts the drain.
            preStop:
              exec:
                command: ["sleep", "5"]
          resources:
            requests:
              cpu: 500m
              memory: 256Mi
            limits:
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            # wentwrongd writes only its state folder (the volume below).
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: state
              mountPath: /var/lib/wentwrong
      volumes:
        - name: state
          emptyDir:
            sizeLimit: 1Gi
