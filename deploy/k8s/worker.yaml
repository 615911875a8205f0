# Workers: stateless; `replicas` is the knob. Each traces one unit at a time on
# all the cores it is given (Rust's available_parallelism follows the CPU limit).
# Memory: measured peak RSS 176 MiB for 64x64 tiles x 1000 bins (the tile histogram
# is tile_w*tile_h*bins*24 bytes, plus the encoded chunk); raise it for more bins.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: lux-worker
  namespace: lux
  labels:
    app.kubernetes.io/name: lux-worker
    app.kubernetes.io/part-of: lux-aurumque
spec:
  replicas: 4
  selector:
    matchLabels:
      app.kubernetes.io/name: lux-worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: lux-worker
        app.kubernetes.io/part-of: lux-aurumque
    spec:
      # On SIGTERM a worker finishes and uploads the unit in hand.
      terminationGracePeriodSeconds: 120
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: worker
          image: lux-worker:0.1.0
          imagePullPolicy: IfNotPresent
          env:
            - name: LUX_COORDINATOR
              value: http://lux-coordinator:7878
            - name: LUX_TOKEN_FILE
              value: /run/secrets/lux/token
            - name: LUX_WORKER_NAME
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
          resources:
            requests:
              cpu: "2"
              memory: 256Mi
            limits:
              cpu: "2"
              memory: 768Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: token
              mountPath: /run/secrets/lux
              readOnly: true
      volumes:
        - name: token
          secret:
            secretName: lux-token
            defaultMode: 0440
