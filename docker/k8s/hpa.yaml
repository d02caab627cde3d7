# More replicas on CPU (a session's cost is mostly CPU: ~0.8 core per 1,000 sessions). Sessions
# are long-lived: scale down slowly (each scale-down drains a pod's sessions, which reconnect).
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: recoil
  labels:
    app.kubernetes.io/name: recoil
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: recoil
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleUp:
      stabilizationWindowSeconds: 30
      policies:
        - type: Pods
          value: 2
          periodSeconds: 60
    scaleDown:
      stabilizationWindowSeconds: 600
      policies:
        - type: Pods
          value: 1
          periodSeconds: 300
