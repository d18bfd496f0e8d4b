# Planning is CPU-bound: scale on CPU (of the request, 1 CPU per pod).
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: dualgrasp
  labels:
    app.kubernetes.io/name: dualgrasp
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: dualgrasp
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300
