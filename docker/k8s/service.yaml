# One address for the replicas. A ClusterIP Service balances connections, not gRPC streams: put
# a gRPC-aware proxy in front (docker/k8s/nginx-grpc.yaml, or an Envoy / service mesh), or let
# clients balance over the headless Service below. Either way server.max_connection_age makes
# clients reconnect now and then, so long-lived sessions spread over new pods too.
apiVersion: v1
kind: Service
metadata:
  name: recoil
  labels:
    app.kubernetes.io/name: recoil
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: recoil
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: kubernetes.io/h2c
---
# Every ready pod's address (DNS A records), for nginx's resolver or client-side balancing.
apiVersion: v1
kind: Service
metadata:
  name: recoil-pods
  labels:
    app.kubernetes.io/name: recoil
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: recoil
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: kubernetes.io/h2c
