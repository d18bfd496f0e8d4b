# A node drain never takes the last ready replica.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: dualgrasp
  labels:
    app.kubernetes.io/name: dualgrasp
spec:
  minAvailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: dualgrasp
