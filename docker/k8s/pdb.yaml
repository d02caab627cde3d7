# Voluntary disruptions (node drains, upgrades) take one replica at a time; its sessions drain
# (readyz 503 first, then UNAVAILABLE) and their clients reconnect to the others.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: recoil
  labels:
    app.kubernetes.io/name: recoil
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: recoil
