apiVersion: apps/v1
kind: Deployment
metadata:
  name: dualgrasp
  labels:
    app.kubernetes.io/name: dualgrasp
spec:
  replicas: 2
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: dualgrasp
  strategy:
    type: RollingUpdate
    rollingUpdate:
      # A new pod is ready before an old one goes: capacity never drops during an update.
      maxSurge: 1
      maxUnavailable: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: dualgrasp
      annotations:
        # Every pod's /metrics, for a Prometheus with the usual pod-annotation discovery
        # (with the Prometheus operator, use a PodMonitor on the `http` port instead).
        prometheus.io/scrape: "true"
        prometheus.io/port: "8000"
        prometheus.io/path: /metrics
    spec:
      # preStop pause + DUALGRASP_GRACEFUL_TIMEOUT_S (8 s) + the server's 1 s margin, with room.
      terminationGracePeriodSeconds: 25
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: dualgrasp
          image: dualgrasp:latest
          imagePullPolicy: IfNotPresent
          ports:
            - name: http
              containerPort: 8000
              protocol: TCP
          envFrom:
            - configMapRef:
                name: dualgrasp-settings
          env:
            # One worker per CPU of the limit (rounded up); DUALGRASP_WORKERS=0 would find
            # the same number from the CFS quota.
            - name: DUALGRASP_WORKERS
              valueFrom:
                resourceFieldRef:
                  containerName: dualgrasp
                  resource: limits.cpu
                  divisor: "1"
            # Bearer keys for /v1/*: kubectl create secret generic dualgrasp-api-keys
            #   --from-literal=api-keys=cell-7-4f9c2e,cell-8-b31d07   (absent: no auth)
            - name: DUALGRASP_API_KEYS
              valueFrom:
                secretKeyRef:
                  name: dualgrasp-api-keys
                  key: api-keys
                  optional: true
          resources:
            requests:
              cpu: "1"
              memory: 512Mi
            limits:
              cpu: "1"
              memory: 1Gi
          securityContext:
            readOnlyRootFilesystem: true
            allowPrivilegeEscalation: false
            privileged: false
            runAsNonRoot: true
            capabilities:
              drop: [ALL]
          # Liveness: the process serves and its pool is alive (never 503 for being busy).
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          # Readiness: the pool can take work (503 while its queue is full or it stops):
          # the Service sends no new requests to a pod that would refuse them.
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 2
            timeoutSeconds: 2
            failureThreshold: 1
            successThreshold: 1
          # Workers import OpenCV at start: up to 60 s before liveness applies.
          startupProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 2
            timeoutSeconds: 2
            failureThreshold: 30
          lifecycle:
            # Let the endpoints controller take the pod out of the Service before SIGTERM
            # (otherwise new requests still arrive and get 503 shutting_down).
            preStop:
              sleep:
                seconds: 5
          volumeMounts:
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir:
            medium: Memory
            sizeLimit: 128Mi
