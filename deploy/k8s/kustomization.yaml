# kubectl apply -k deploy/k8s   (create the lux-token Secret first; see secret.example.yaml)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - namespace.yaml
  - coordinator.yaml
  - worker.yaml
# Set newName to where you pushed the images (the manifests name them
# lux-coordinator and lux-worker, which no cluster can pull as they are).
images:
  - name: lux-coordinator
    newName: registry.example.com/lux/lux-coordinator
    newTag: "0.1.0"
  - name: lux-worker
    newName: registry.example.com/lux/lux-worker
    newTag: "0.1.0"
