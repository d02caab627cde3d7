# recoil's configuration in the cluster: config/default.toml's keys that differ here (the rest
# keep the defaults compiled into the binary; `recoil serve --print-config` shows the merge).
# tests/k8s_manifests.rs checks that this TOML is a valid recoil configuration.
apiVersion: v1
kind: ConfigMap
metadata:
  name: recoil-config
  labels:
    app.kubernetes.io/name: recoil
data:
  recoil.toml: |
    [server]
    listen = "0.0.0.0:50051"
    # Longer than the readiness probe's period x failureThreshold (5 s): endpoints are removed
    # before streams are told to close.
    drain_seconds = 10.0
    shutdown_grace = 20.0
    http2_keepalive_interval = 20.0
    http2_keepalive_timeout = 10.0
    # Clients reconnect every ~10 min (GOAWAY), so new pods get their share of long-lived
    # streams after a scale-up.
    max_connection_age = 600.0
    max_connection_age_grace = 60.0
    worker_threads = 0

    [limits]
    # Sized with the pod's memory limit (deployment.yaml): base + 2,048 x ~170 KiB.
    max_sessions = 2048
    max_pushes_in_flight = 128
    shed_retry_ms = 250
    send_queue = 128

    [data]
    # Fetched by the init container (a `recoil db snapshot` file and its .sha256).
    database = "/data/recoil.db"
    build_if_missing = false
