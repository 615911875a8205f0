apiVersion: v1
kind: Namespace
metadata:
  name: lux
  labels:
    app.kubernetes.io/part-of: lux-aurumque
