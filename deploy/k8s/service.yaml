apiVersion: v1
kind: Service
metadata:
  name: dualgrasp
  labels:
    app.kubernetes.io/name: dualgrasp
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: dualgrasp
  ports:
    - name: http
      port: 8000
      targetPort: http
      protocol: TCP
