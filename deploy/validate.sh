#!/usr/bin/env bash
# Offline checks of the deployment files: `docker compose config` on the
# compose file and the Kubernetes manifests against the API schemas
# (kubernetes-validate from PyPI carries them; installed if missing).
set -euo pipefail
cd "$(dirname "$0")/.."

if docker compose version > /dev/null 2>&1; then
  compose=(docker compose)
else
  compose=(docker-compose)
fi
secret=$(mktemp)
trap 'rm -f "$secret"' EXIT
echo validate > "$secret"
LUX_TOKEN_SECRET=$secret "${compose[@]}" --file deploy/docker-compose.yml config --quiet
echo "deploy/docker-compose.yml: valid (${compose[*]} config)"

if ! python3 -m kubernetes_validate --version > /dev/null 2>&1; then
  python3 -m pip install --quiet --disable-pip-version-check kubernetes-validate
fi
manifests=(deploy/k8s/namespace.yaml deploy/k8s/coordinator.yaml deploy/k8s/worker.yaml deploy/k8s/secret.example.yaml)
python3 -m kubernetes_validate --strict "${manifests[@]}"
# kustomization.yaml is not an API object; check it names exactly the manifests above.
for f in namespace.yaml coordinator.yaml worker.yaml; do
  grep -q "^  - $f$" deploy/k8s/kustomization.yaml || { echo "kustomization.yaml does not list $f" >&2; exit 1; }
done
echo "deploy/k8s: valid"
