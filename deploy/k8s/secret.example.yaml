# The bearer token every client and worker presents. Do not apply this file as is:
# create the Secret with a random token instead,
#   kubectl -n lux create secret generic lux-token --from-literal=token="$(head -c 32 /dev/urandom | base64)"
apiVersion: v1
kind: Secret
metadata:
  name: lux-token
  namespace: lux
type: Opaque
stringData:
  token: replace-me-with-a-long-random-token
