# The coordinator: one replica (it owns the store), its data on a PersistentVolumeClaim.
# Memory: measured peak RSS 404 MiB for a 1920x1080x1000-bin job with the default
# 256 MiB shard budget (scripts/bench-memory.sh), 323-362 MiB for the default
# 640x480x200 render; finalising holds one full-frame shard. Raise the limit with
# LUX_SHARD_MIB.
apiVersion: v1
kind: Service
metadata:
  name: lux-coordinator
  namespace: lux
  labels:
    app.kubernetes.io/name: lux-coordinator
    app.kubernetes.io/part-of: lux-aurumque
spec:
  selector:
    app.kubernetes.io/name: lux-coordinator
  ports:
    - name: http
      port: 7878
      targetPort: http
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: lux-coordinator
  namespace: lux
  labels:
    app.kubernetes.io/name: lux-coordinator
    app.kubernetes.io/part-of: lux-aurumque
spec:
  serviceName: lux-coordinator
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: lux-coordinator
  template:
    metadata:
      labels:
        app.kubernetes.io/name: lux-coordinator
        app.kubernetes.io/part-of: lux-aurumque
    spec:
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: coordinator
          image: lux-coordinator:0.1.0
          imagePullPolicy: IfNotPresent
          env:
            - name: LUX_LISTEN
              value: "0.0.0.0:7878"
            - name: LUX_DATA
              value: /data
            - name: LUX_TOKEN_FILE
              value: /run/secrets/lux/token
            - name: LUX_LEASE_TTL_S
              value: "30"
            - name: LUX_SHARD_MIB
              value: "256"
          ports:
            - name: http
              containerPort: 7878
          readinessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 5
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            initialDelaySeconds: 10
            periodSeconds: 10
            failureThreshold: 6
          resources:
            requests:
              cpu: "1"
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /data
            - name: token
              mountPath: /run/secrets/lux
              readOnly: true
      volumes:
        - name: token
          secret:
            secretName: lux-token
            defaultMode: 0440
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            # A 640x480x200-bin job keeps ~0.5 GB of accumulators and outputs;
            # a 1920x1080x1000-bin one 4.5 GB (scripts/bench-memory.sh).
            storage: 50Gi
