# kubectl apply -k deploy/k8s   (create the lux-token Secret first; see secret.example.yaml)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - namespace.yaml
  - coordinator.yaml
  - worker.yaml
images:
  - name: lux-coordinator
    newTag: "0.1.0"
  - name: lux-worker
    newTag: "0.1.0"
