# kubectl apply -k deploy/k8s   (set the image: kustomize edit set image dualgrasp=REG/dualgrasp:TAG)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
  - pairs:
      app.kubernetes.io/part-of: dualgrasp
resources:
  - configmap.yaml
  - deployment.yaml
  - service.yaml
  - pdb.yaml
  - hpa.yaml
images:
  - name: dualgrasp
    newTag: latest
