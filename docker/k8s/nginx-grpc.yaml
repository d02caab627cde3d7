# A gRPC-aware balancer in front of the recoil pods: nginx resolves the headless Service
# (every ready pod) and balances per stream, least open sessions first (docker/nginx.conf and
# docs/operations.md explain the settings). `resolve` on an upstream server needs nginx >= 1.27.3.
apiVersion: v1
kind: ConfigMap
metadata:
  name: recoil-nginx
  labels:
    app.kubernetes.io/name: recoil-nginx
data:
  nginx.conf: |
    worker_processes auto;
    pid /tmp/nginx.pid;
    events {}
    http {
      client_body_temp_path /tmp/client_body;
      proxy_temp_path /tmp/proxy;
      resolver kube-dns.kube-system.svc.cluster.local valid=5s;
      upstream recoil {
        zone recoil 64k;
        least_conn;
        server recoil-pods.default.svc.cluster.local:50051 resolve max_fails=1 fail_timeout=5s;
      }
      server {
        listen 8080 http2;
        client_max_body_size 1m;
        keepalive_time 1h;
        grpc_read_timeout 1h;
        grpc_send_timeout 1h;
        grpc_socket_keepalive on;
        grpc_next_upstream error timeout;
        grpc_next_upstream_tries 2;
        location /recoil.v1.Recoil/ { grpc_pass grpc://recoil; }
        location /grpc. { grpc_pass grpc://recoil; }
        location / { proxy_pass http://recoil; proxy_http_version 1.1; }
      }
    }
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: recoil-nginx
  labels:
    app.kubernetes.io/name: recoil-nginx
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: recoil-nginx
  template:
    metadata:
      labels:
        app.kubernetes.io/name: recoil-nginx
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 101
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: nginx
          image: nginx:1.27-alpine
          ports:
            - name: grpc
              containerPort: 8080
          readinessProbe:
            tcpSocket:
              port: grpc
            periodSeconds: 5
          resources:
            requests:
              cpu: 250m
              memory: 64Mi
            limits:
              memory: 256Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: config
              mountPath: /etc/nginx/nginx.conf
              subPath: nginx.conf
              readOnly: true
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: config
          configMap:
            name: recoil-nginx
        - name: tmp
          emptyDir: {}
---
apiVersion: v1
kind: Service
metadata:
  name: recoil-lb
  labels:
    app.kubernetes.io/name: recoil-nginx
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: recoil-nginx
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: kubernetes.io/h2c
