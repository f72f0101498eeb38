# frametree-server's configuration: each FLAGS_<name> sets --<name> (the server is started with
# --tryfromenv; README.md, "Server flags"). Edit here, never in the image.
#
# Production: serve TLS with a Secret `frametree-tls` (kubectl create secret tls frametree-tls
# --cert=server.pem --key=server.key) and tokens with a Secret `frametree-auth` (kubectl create
# secret generic frametree-auth --from-file=auth.txt); both are mounted by frametree.yaml. Then
# set FLAGS_insecure to "false" and uncomment the lines below.
apiVersion: v1
kind: ConfigMap
metadata:
  name: frametree-config
  labels: {app.kubernetes.io/name: frametree, app.kubernetes.io/part-of: frametree}
data:
  FLAGS_listen: "0.0.0.0:50051"
  FLAGS_store: "etcd://etcd-0.etcd:2379,etcd-1.etcd:2379,etcd-2.etcd:2379/frametree"
  FLAGS_insecure: "true"
  FLAGS_shutdown_grace: "5s"
  # FLAGS_tls_cert: /etc/frametree/tls/tls.crt
  # FLAGS_tls_key: /etc/frametree/tls/tls.key
  # FLAGS_auth_file: /etc/frametree/auth/auth.txt
  # The readiness probe (frametree health) verifies the server's certificate with this CA:
  # FRAMETREE_CA: /etc/frametree/tls/ca.crt
  # FRAMETREE_TLS_SERVER_NAME: frametree
