# recoil replicas. Each pod's init container fetches the database snapshot (made with
# `recoil db snapshot --out recoil.db`, published with its recoil.db.sha256 beside it) and checks
# its hash; replicas share nothing else. A new snapshot: change SNAPSHOT_URL (a rolling update),
# or put the file in place in a running pod and `kill -HUP 1` / POST /admin/reload.
#
# Resources, measured on the 2-core development machine (release build, the sample database of
# 344 clips; docs/operations.md): an idle server 141 MiB RSS; 142 KiB more per session at 1,000
# sessions x 30 poses/s with a push every 2 s (README: 120-170 KiB per session up to 1,950);
# 0.7-0.8 core per 1,000 such sessions. Requests: 141 MiB + 1,000 x 170 KiB = 307 MiB -> 320Mi,
# one core; limit: 141 MiB + max_sessions (2,048) x 170 KiB = 481 MiB, + 30 % -> 640Mi.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: recoil
  labels:
    app.kubernetes.io/name: recoil
spec:
  replicas: 2
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: recoil
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 1
      maxUnavailable: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: recoil
    spec:
      # drain_seconds (10) + shutdown_grace (20) + margin.
      terminationGracePeriodSeconds: 40
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      initContainers:
        - name: fetch-snapshot
          image: curlimages/curl:8.11.1
          env:
            - name: SNAPSHOT_URL
              value: "https://snapshots.example.internal/recoil/recoil.db"
          command: ["/bin/sh", "-c"]
          args:
            - |
              set -eu
              curl -fsSL --retry 5 "$SNAPSHOT_URL" -o /data/recoil.db.incoming
              curl -fsSL --retry 5 "$SNAPSHOT_URL.sha256" -o /data/recoil.db.sha256
              want=$(cut -d' ' -f1 /data/recoil.db.sha256)
              echo "$want  /data/recoil.db.incoming" | sha256sum -c -
              mv /data/recoil.db.incoming /data/recoil.db
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          resources:
            requests:
              cpu: 100m
              memory: 64Mi
            limits:
              memory: 128Mi
          volumeMounts:
            - name: data
              mountPath: /data
      containers:
        - name: recoil
          image: recoil:latest
          args: ["serve", "--config", "/etc/recoil/recoil.toml"]
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
          env:
            - name: RUST_LOG
              value: info
          # gRPC and HTTP share the port; the probes speak plain HTTP/1.1.
          startupProbe:
            httpGet:
              path: /healthz
              port: grpc
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            httpGet:
              path: /readyz
              port: grpc
            periodSeconds: 5
            failureThreshold: 1
            timeoutSeconds: 2
          livenessProbe:
            httpGet:
              path: /healthz
              port: grpc
            periodSeconds: 10
            failureThreshold: 3
            timeoutSeconds: 2
          resources:
            requests:
              cpu: "1"
              memory: 320Mi
            limits:
              memory: 640Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /data
            - name: config
              mountPath: /etc/recoil
              readOnly: true
      volumes:
        - name: data
          emptyDir:
            sizeLimit: 2Gi
        - name: config
          configMap:
            name: recoil-config
