"""End-to-end: TLS, mTLS, tokens with roles and prefixes, against the real frametree-server.

Certificates are made at test time with Debian's openssl (a CA, a server certificate for
localhost/127.0.0.1, client certificates, a second CA and an expired client certificate), in a
temporary directory. Every server listens on loopback and is ended by its own pid.
"""

import hashlib
import os
import signal
import subprocess
import sys
import tempfile
import unittest

import grpc

import ft_e2e
from ft_e2e import ServerProcess, cli, run_server

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "interop"))
import ft_proto  # noqa: E402
from ft_proto import error_detail, pb, pb_grpc  # noqa: E402

EXIT_UNAVAILABLE = 3
EXIT_AUTH = 7
EXIT_USAGE = 2

TOKENS = {
    "reader": "tok-reader-5f1c",
    "robot1": "tok-robot1-9a2e",
    "admin": "tok-admin-77b0",
}


def openssl(*args, cwd):
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=60)


class Certs:
    """A throwaway PKI in `d`."""

    def __init__(self, d):
        self.d = d
        self._ca("ca")
        self._ca("other_ca")
        self._leaf("server", "ca", "localhost",
                   "subjectAltName=DNS:localhost,IP:127.0.0.1,IP:::1\n"
                   "extendedKeyUsage=serverAuth\n")
        self._leaf("robot1", "ca", "robot1.example",
                   "subjectAltName=DNS:robot1.example\nextendedKeyUsage=clientAuth\n")
        self._leaf("stranger", "ca", "stranger.example",
                   "subjectAltName=DNS:stranger.example\nextendedKeyUsage=clientAuth\n")
        self._leaf("rogue", "other_ca", "robot1.example",
                   "subjectAltName=DNS:robot1.example\nextendedKeyUsage=clientAuth\n")
        self._expired("expired", "ca", "robot1.example")
        self._expired("expired_server", "ca", "localhost")

    def path(self, name):
        return os.path.join(self.d, name)

    def read(self, name):
        with open(self.path(name), "rb") as f:
            return f.read()

    def _ca(self, name):
        openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
                "-nodes", "-keyout", f"{name}.key", "-out", f"{name}.pem", "-days", "2",
                "-subj", f"/CN=frametree test {name}", cwd=self.d)

    def _csr(self, name, cn):
        openssl("req", "-new", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
                "-nodes", "-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj", f"/CN={cn}",
                cwd=self.d)

    def _leaf(self, name, ca, cn, extensions):
        self._csr(name, cn)
        with open(self.path(f"{name}.ext"), "w") as f:
            f.write("basicConstraints=CA:FALSE\n" + extensions)
        openssl("x509", "-req", "-in", f"{name}.csr", "-CA", f"{ca}.pem", "-CAkey", f"{ca}.key",
                "-CAcreateserial", "-out", f"{name}.pem", "-days", "2", "-extfile", f"{name}.ext",
                cwd=self.d)

    def _expired(self, name, ca, cn):
        # `openssl ca` is the one that takes explicit validity dates.
        self._csr(name, cn)
        db = os.path.join(self.d, f"{name}-db")
        os.makedirs(db)
        open(os.path.join(db, "index.txt"), "w").close()
        with open(os.path.join(db, "serial"), "w") as f:
            f.write("1000\n")
        with open(self.path(f"{name}.cnf"), "w") as f:
            f.write(f"[ca]\ndefault_ca=test\n[test]\ndatabase={db}/index.txt\n"
                    f"new_certs_dir={db}\nserial={db}/serial\ndefault_md=sha256\n"
                    "policy=any\n[any]\ncommonName=supplied\n")
        openssl("ca", "-batch", "-config", f"{name}.cnf", "-cert", f"{ca}.pem", "-keyfile",
                f"{ca}.key", "-in", f"{name}.csr", "-out", f"{name}.pem", "-notext",
                "-startdate", "20200101000000Z", "-enddate", "20200102000000Z", cwd=self.d)


def auth_file_text(tokens):
    lines = ["# frametree auth file written by security_test"]
    roles = {"reader": "read", "robot1": "write robot1/", "admin": "admin"}
    for name, token in tokens.items():
        lines.append(f"sha256:{hashlib.sha256(token.encode()).hexdigest()} {name} {roles[name]}")
    lines.append("x509:robot1.example robot1-cert write robot1/")
    return "\n".join(lines) + "\n"


def bearer(token):
    return (("authorization", f"Bearer {token}"),)


class SecurityTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory(prefix="frametree-security-")
        cls.certs = Certs(cls.tmp.name)
        cls.auth_file = os.path.join(cls.tmp.name, "auth.txt")
        with open(cls.auth_file, "w") as f:
            f.write(auth_file_text(TOKENS))
        cls.token_files = {}
        for name, token in TOKENS.items():
            path = os.path.join(cls.tmp.name, f"{name}.token")
            with open(path, "w") as f:
                f.write(token + "\n")
            cls.token_files[name] = path

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def tls_flags(self, mtls=False):
        flags = [f"--tls_cert={self.certs.path('server.pem')}",
                 f"--tls_key={self.certs.path('server.key')}"]
        if mtls:
            flags.append(f"--tls_client_ca={self.certs.path('ca.pem')}")
        return flags

    def assert_no_token_logged(self, server):
        log = "".join(server.log)
        for token in TOKENS.values():
            self.assertNotIn(token, log)

    # -------------------------------------------------------------------------- plaintext

    def test_plaintext_off_loopback_needs_insecure(self):
        r = run_server("--listen=0.0.0.0:0")
        self.assertEqual(r.returncode, EXIT_USAGE, r.stderr)
        self.assertIn("--insecure", r.stderr)
        self.assertIn("0.0.0.0:0", r.stderr)
        with ServerProcess("--insecure", listen="0.0.0.0:0") as server:
            self.assertIn("PLAINTEXT", "".join(server.log))
            code, out, err = cli("health", server=f"127.0.0.1:{server.port}")
            self.assertEqual(code, 0, err)
            self.assertEqual(server.stop(), 0)
        # Loopback and unix sockets need nothing.
        with ServerProcess() as server:
            self.assertNotIn("PLAINTEXT", "".join(server.log))
            self.assertEqual(server.stop(), 0)

    def test_bad_tls_files_refuse_to_start(self):
        cases = [
            ([f"--tls_cert={self.certs.path('server.pem')}"], "--tls_cert and --tls_key"),
            ([f"--tls_cert={self.certs.path('missing.pem')}",
              f"--tls_key={self.certs.path('server.key')}"], "cannot read"),
            ([f"--tls_cert={self.certs.path('server.key')}",
              f"--tls_key={self.certs.path('server.key')}"], "holds no PEM certificate"),
            ([f"--tls_cert={self.certs.path('server.pem')}",
              f"--tls_key={self.certs.path('robot1.key')}"], "does not match the certificate"),
            ([f"--tls_cert={self.certs.path('expired_server.pem')}",
              f"--tls_key={self.certs.path('expired_server.key')}"], "has expired"),
            ([f"--tls_client_ca={self.certs.path('ca.pem')}"], "--tls_client_ca needs"),
            ([f"--auth_file={self.certs.path('missing.txt')}"], "--auth_file: cannot read"),
        ]
        for flags, message in cases:
            r = run_server(*flags)
            self.assertNotEqual(r.returncode, 0, flags)
            self.assertIn(message, r.stderr, flags)

    # -------------------------------------------------------------------------------- TLS

    def test_tls_serves_verified_clients_and_refuses_plaintext_and_wrong_ca(self):
        with ServerProcess(*self.tls_flags()) as server:
            self.assertIn("with TLS", "".join(server.log))
            ca = f"--ca={self.certs.path('ca.pem')}"
            code, _, err = cli(ca, "put", "world", server=server.address)
            self.assertEqual(code, 0, err)
            code, _, err = cli(ca, "put", "base", "--parent=world", "--static",
                               "--translation=1,2,3", server=server.address)
            self.assertEqual(code, 0, err)
            code, out, err = cli(ca, "apply", "world", "base", "1,0,0", server=server.address)
            self.assertEqual(code, 0, err)
            self.assertIn("2.000000,2.000000,3.000000", out)
            # Plaintext to a TLS port, and TLS trusting another CA, fail cleanly...
            code, _, err = cli("--timeout=3s", "get", "base", server=server.address)
            self.assertEqual(code, EXIT_UNAVAILABLE, err)
            code, _, err = cli("--timeout=3s", f"--ca={self.certs.path('other_ca.pem')}", "get",
                               "base", server=server.address)
            self.assertEqual(code, EXIT_UNAVAILABLE, err)
            # ... and the server goes on serving.
            code, out, err = cli(ca, "get", "base", server=server.address)
            self.assertEqual(code, 0, err)
            code, out, err = cli(ca, "health", server=server.address)
            self.assertEqual(code, 0, err)
            self.assertTrue(out.strip().endswith("SERVING"), out)
            self.assertEqual(server.stop(), 0)

    def test_mtls_requires_a_certificate_of_the_ca(self):
        flags = self.tls_flags(mtls=True) + [f"--auth_file={self.auth_file}"]
        with ServerProcess(*flags) as server:
            self.assertIn("with mTLS", "".join(server.log))
            ca = f"--ca={self.certs.path('ca.pem')}"

            def as_client(name, *args):
                return cli("--timeout=3s", ca, f"--cert={self.certs.path(name + '.pem')}",
                           f"--key={self.certs.path(name + '.key')}", *args,
                           server=server.address)

            # The admin token over mTLS (a token wins over the certificate) sets up the tree.
            env_admin = ["--token_file=" + self.token_files["admin"]]
            code, _, err = as_client("robot1", *env_admin, "put", "world")
            self.assertEqual(code, 0, err)
            # robot1's certificate (x509:robot1.example, write robot1/) writes under robot1/.
            code, _, err = as_client("robot1", "put", "robot1/base", "--parent=world", "--static")
            self.assertEqual(code, 0, err)
            code, out, err = as_client("robot1", "--json", "get", "robot1/base")
            self.assertEqual(code, 0, err)
            self.assertIn('"authority":"robot1-cert"', out.replace(" ", ""))
            code, _, err = as_client("robot1", "put", "robot2/base", "--parent=world", "--static")
            self.assertEqual(code, EXIT_AUTH, err)
            self.assertIn("PERMISSION_DENIED", err)
            self.assertIn("robot2/base", err)
            # A certificate of the CA that the auth file does not list: UNAUTHENTICATED.
            code, _, err = as_client("stranger", "get", "robot1/base")
            self.assertEqual(code, EXIT_AUTH, err)
            self.assertIn("UNAUTHENTICATED", err)
            # No certificate, one of another CA, an expired one: the handshake fails.
            code, _, err = cli("--timeout=3s", ca, "get", "robot1/base", server=server.address)
            self.assertEqual(code, EXIT_UNAVAILABLE, err)
            for bad in ("rogue", "expired"):
                code, _, err = as_client(bad, "get", "robot1/base")
                self.assertEqual(code, EXIT_UNAVAILABLE, (bad, err))
            # Health needs no credentials beyond the handshake.
            code, out, err = as_client("stranger", "health")
            self.assertEqual(code, 0, err)
            self.assertTrue(out.strip().endswith("SERVING"), out)
            self.assertEqual(server.stop(), 0)
            self.assert_no_token_logged(server)

    # ----------------------------------------------------------------------------- tokens

    def test_every_rpc_refuses_callers_without_credentials(self):
        """Fails if any RPC of the service (from its descriptor) skips the auth check."""
        with ServerProcess(f"--auth_file={self.auth_file}") as server:
            with grpc.insecure_channel(server.address) as channel:
                service = pb.DESCRIPTOR.services_by_name["FrameTree"]
                self.assertGreaterEqual(len(service.methods), 11)
                for method in service.methods:
                    path = f"/{service.full_name}/{method.name}"
                    for metadata in ((), bearer("not-a-token")):
                        with self.subTest(method=method.name, metadata=bool(metadata)):
                            if method.server_streaming:
                                call = channel.unary_stream(path)
                                with self.assertRaises(grpc.RpcError) as ctx:
                                    list(call(b"", metadata=metadata, timeout=5))
                            else:
                                call = channel.unary_unary(path)
                                with self.assertRaises(grpc.RpcError) as ctx:
                                    call(b"", metadata=metadata, timeout=5)
                            self.assertEqual(ctx.exception.code(),
                                             grpc.StatusCode.UNAUTHENTICATED)
                # Health stays open; reflection is off with an auth file (--reflection=auto).
                health = channel.unary_unary("/grpc.health.v1.Health/Check")
                self.assertEqual(health(b"", timeout=5), b"\x08\x01")  # status: SERVING
                reflection = channel.stream_stream(
                    "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo")
                with self.assertRaises(grpc.RpcError) as ctx:
                    list(reflection(iter([b"\x3a\x00"]), timeout=5))  # list_services: ""
                self.assertEqual(ctx.exception.code(), grpc.StatusCode.UNIMPLEMENTED)
            self.assertEqual(server.stop(), 0)
        with ServerProcess(f"--auth_file={self.auth_file}", "--reflection=on") as server:
            with grpc.insecure_channel(server.address) as channel:
                reflection = channel.stream_stream(
                    "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo")
                replies = list(reflection(iter([b"\x3a\x00"]), timeout=5))
                self.assertEqual(len(replies), 1)
                self.assertIn(b"frametree.v1.FrameTree", replies[0])
            self.assertEqual(server.stop(), 0)

    def test_roles_and_prefixes_through_the_cli(self):
        with ServerProcess(f"--auth_file={self.auth_file}") as server:
            def as_(name, *args):
                return cli(f"--token_file={self.token_files[name]}", *args, server=server.address)

            self.assertEqual(as_("admin", "put", "world")[0], 0)
            self.assertEqual(as_("robot1", "put", "robot1/base", "--parent=world", "--static",
                                 "--translation=1,0,0")[0], 0)
            code, _, err = as_("robot1", "put", "robot2/base", "--parent=world", "--static")
            self.assertEqual(code, EXIT_AUTH, err)
            self.assertIn("'robot1' (role write, frames robot1/) may not write frame "
                          "'robot2/base'", err)
            code, _, err = as_("reader", "put", "robot1/x", "--parent=world", "--static")
            self.assertEqual(code, EXIT_AUTH, err)
            self.assertIn("PutFrames needs role write; 'reader' has role read", err)
            code, out, err = as_("reader", "lookup", "world", "robot1/base")
            self.assertEqual(code, 0, err)
            code, _, err = as_("reader", "stats")
            self.assertEqual(code, EXIT_AUTH, err)
            self.assertEqual(as_("admin", "stats")[0], 0)
            # The token may come from the environment instead of a file.
            env = dict(os.environ, FRAMETREE_TOKEN=TOKENS["reader"])
            r = subprocess.run([ft_e2e.CLI, f"--server={server.address}", "get", "world"],
                               capture_output=True, text=True, timeout=30, env=env)
            self.assertEqual(r.returncode, 0, r.stderr)
            code, _, err = cli("get", "world", server=server.address)
            self.assertEqual(code, EXIT_AUTH, err)
            self.assertIn("UNAUTHENTICATED", err)
            self.assertEqual(server.stop(), 0)
            self.assert_no_token_logged(server)

    def test_sighup_reloads_tokens_without_dropping_connections(self):
        auth = os.path.join(self.tmp.name, "reload.txt")
        with open(auth, "w") as f:
            f.write(auth_file_text(TOKENS))
        with ServerProcess(f"--auth_file={auth}") as server:
            with grpc.insecure_channel(server.address) as channel:
                stub = pb_grpc.FrameTreeStub(channel)
                put = pb.PutFramesRequest()
                put.operations.add().upsert.name = "world"
                stub.PutFrames(put, metadata=bearer(TOKENS["admin"]), timeout=5)
                # Watch streams opened before the reload: the reader's token stays, robot1's
                # is revoked (its WatchTransform of robot1/... and WatchTree must end).
                watch = stub.WatchTree(pb.WatchTreeRequest(), metadata=bearer(TOKENS["reader"]),
                                       timeout=30)
                first = next(watch)
                self.assertTrue(first.snapshot)
                put_arm = pb.PutFramesRequest()
                put_arm.operations.add().upsert.name = "robot1/arm"
                put_arm.operations[0].upsert.parent = "world"
                put_arm.operations[0].upsert.pose.rotation_translation.rotation.w = 1
                stub.PutFrames(put_arm, metadata=bearer(TOKENS["admin"]), timeout=5)
                self.assertEqual(next(watch).changes[0].frame.name, "robot1/arm")
                revoked_tree = stub.WatchTree(pb.WatchTreeRequest(root="robot1/arm"),
                                              metadata=bearer(TOKENS["robot1"]), timeout=30)
                self.assertTrue(next(revoked_tree).snapshot)
                revoked_transform = stub.WatchTransform(
                    pb.WatchTransformRequest(lookup=pb.LookupRequest(
                        target_frame="robot1/arm", source_frame="robot1/arm")),
                    metadata=bearer(TOKENS["robot1"]), timeout=30)
                self.assertTrue(next(revoked_transform).HasField("value"))
                new_admin = "tok-new-admin-31d4"
                with open(auth, "w") as f:
                    f.write(f"sha256:{hashlib.sha256(new_admin.encode()).hexdigest()} "
                            "admin2 admin\n")
                    f.write(f"sha256:{hashlib.sha256(TOKENS['reader'].encode()).hexdigest()} "
                            "reader read\n")
                mark = server.log_mark()
                server.proc.send_signal(signal.SIGHUP)
                server.wait_for_log("SIGHUP: auth reloaded", since=mark)
                for stream in (revoked_tree, revoked_transform):
                    with self.assertRaises(grpc.RpcError) as ended:
                        for _ in stream:
                            pass
                    self.assertEqual(ended.exception.code(), grpc.StatusCode.UNAUTHENTICATED)
                    self.assertIn("credentials reloaded", ended.exception.details())
                    detail = error_detail(ended.exception)
                    self.assertIsNotNone(detail)
                    self.assertEqual(detail.code, grpc.StatusCode.UNAUTHENTICATED.value[0])
                with self.assertRaises(grpc.RpcError) as old_token:
                    stub.GetStats(pb.GetStatsRequest(), metadata=bearer(TOKENS["admin"]),
                                  timeout=5)
                self.assertEqual(old_token.exception.code(), grpc.StatusCode.UNAUTHENTICATED)
                stub.GetStats(pb.GetStatsRequest(), metadata=bearer(new_admin), timeout=5)
                # The old stream and the same channel still work.
                put.operations[0].upsert.name = "base"
                put.operations[0].upsert.parent = "world"
                put.operations[0].upsert.kind = pb.FRAME_KIND_STATIC
                put.operations[0].upsert.pose.rotation_translation.rotation.w = 1
                response = stub.PutFrames(put, metadata=bearer(new_admin), timeout=5)
                event = next(watch)  # the reader's stream goes on
                self.assertEqual(event.revision, response.revision)
                watch.cancel()
                # A broken file keeps the policy in force.
                with open(auth, "w") as f:
                    f.write("sha256:broken admin2 admin\n")
                mark = server.log_mark()
                server.proc.send_signal(signal.SIGHUP)
                server.wait_for_log("the previous one stays in force", since=mark)
                stub.GetStats(pb.GetStatsRequest(), metadata=bearer(new_admin), timeout=5)
            self.assertEqual(server.stop(), 0)
            log = "".join(server.log)
            self.assertIn("auth reloaded", log)
            self.assertIn("the previous one stays in force", log)
            self.assertNotIn(new_admin, log)
            self.assert_no_token_logged(server)


if __name__ == "__main__":
    unittest.main()
