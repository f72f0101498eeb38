# frametree: 2 replicas of frametree-server on the etcd cluster of etcd.yaml, behind the Service
# `frametree` (gRPC on 50051). A replica keeps no state of its own (etcd holds the tree), so it
# is a Deployment. Configuration: config.yaml (environment) and the Secrets mounted below.
apiVersion: v1
kind: Service
metadata:
  name: frametree
  labels: {app.kubernetes.io/name: frametree, app.kubernetes.io/part-of: frametree}
spec:
  selector: {app.kubernetes.io/name: frametree}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc, appProtocol: grpc}
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: frametree
  labels: {app.kubernetes.io/name: frametree, app.kubernetes.io/part-of: frametree}
spec:
  replicas: 2
  selector:
    matchLabels: {app.kubernetes.io/name: frametree}
  strategy:
    type: RollingUpdate
    rollingUpdate: {maxUnavailable: 0, maxSurge: 1}
  template:
    metadata:
      labels: {app.kubernetes.io/name: frametree, app.kubernetes.io/part-of: frametree}
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
      # SIGTERM: health goes NOT_SERVING, in-flight calls get --shutdown_grace, then exit 0.
      terminationGracePeriodSeconds: 30
      affinity:
        podAntiAffinity:
          preferredDuringSchedulingIgnoredDuringExecution:
            - weight: 100
              podAffinityTerm:
                topologyKey: kubernetes.io/hostname
                labelSelector:
                  matchLabels: {app.kubernetes.io/name: frametree}
      containers:
        - name: frametree
          image: frametree:latest
          imagePullPolicy: IfNotPresent
          args:
            - --tryfromenv=listen,store,insecure,tls_cert,tls_key,tls_client_ca,auth_file,read_outside_prefix,reflection,replica_read_wait,shutdown_grace,max_frames,max_watchers,max_batch,max_message_mb,max_concurrent_streams,memory_quota_mb,max_metadata_kb,history_window,max_samples,retained_revisions,watch_fanout_threads,keepalive_time,keepalive_timeout
          envFrom:
            - configMapRef: {name: frametree-config}
          ports:
            - {name: grpc, containerPort: 50051}
          # The gRPC health check (grpc.health.v1) through the image's CLI, which also verifies
          # a TLS server ($FRAMETREE_CA): Kubernetes' own grpc probe cannot. NOT_SERVING until
          # the replica has caught up with etcd, and while its watch is down.
          startupProbe:
            exec: {command: [frametree, --timeout=3s, health]}
            periodSeconds: 2
            timeoutSeconds: 5
            failureThreshold: 60
          readinessProbe:
            exec: {command: [frametree, --timeout=3s, health]}
            periodSeconds: 5
            timeoutSeconds: 5
            failureThreshold: 2
          # Alive while it accepts connections: an etcd outage makes it unready, not restarted.
          livenessProbe:
            tcpSocket: {port: grpc}
            periodSeconds: 10
            failureThreshold: 6
          resources:
            requests: {cpu: 250m, memory: 256Mi}
            limits: {memory: 2Gi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          volumeMounts:
            - {name: tls, mountPath: /etc/frametree/tls, readOnly: true}
            - {name: auth, mountPath: /etc/frametree/auth, readOnly: true}
      volumes:
        - name: tls
          secret: {secretName: frametree-tls, optional: true}
        - name: auth
          secret: {secretName: frametree-auth, optional: true}
---
# At most one replica down at a time for voluntary disruptions.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: frametree
  labels: {app.kubernetes.io/name: frametree, app.kubernetes.io/part-of: frametree}
spec:
  maxUnavailable: 1
  selector:
    matchLabels: {app.kubernetes.io/name: frametree}
