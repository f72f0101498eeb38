# The CLI as a one-off Job: prints the tree through the Service `frametree`. Copy it and change
# `args` for other commands (docs/cli.md); kubectl delete job frametree-cli before running again.
apiVersion: batch/v1
kind: Job
metadata:
  name: frametree-cli
  labels: {app.kubernetes.io/name: frametree-cli, app.kubernetes.io/part-of: frametree}
spec:
  backoffLimit: 6
  ttlSecondsAfterFinished: 3600
  template:
    metadata:
      labels: {app.kubernetes.io/name: frametree-cli, app.kubernetes.io/part-of: frametree}
    spec:
      restartPolicy: OnFailure
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: frametree
          image: frametree:latest
          imagePullPolicy: IfNotPresent
          command: [frametree]
          args: [--server=frametree:50051, --timeout=10s, tree]
          resources:
            requests: {cpu: 50m, memory: 32Mi}
            limits: {memory: 128Mi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
