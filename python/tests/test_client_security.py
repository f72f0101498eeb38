"""frametree.Client with TLS, mTLS and bearer tokens, against servers started with test
certificates and an auth file as tests/e2e/security_test.py makes them: a throwaway PKI made
with Debian's openssl in a temporary directory (a CA, a server certificate for localhost and
127.0.0.1, a client certificate, a second CA), tokens stored as sha256 in the auth file."""

import hashlib
import os
import shutil
import subprocess

import pytest

import frametree
from frametree import Transform, errors

if shutil.which("openssl") is None:
    pytest.skip("openssl is not installed (scripts/install-deps.sh test installs it)",
                allow_module_level=True)

TOKENS = {"reader": "tok-reader-3c1d", "robot1": "tok-robot1-8e4a", "admin": "tok-admin-51f0"}
ROLES = {"reader": "read", "robot1": "write robot1/", "admin": "admin"}


def openssl(d, *args):
    subprocess.run(["openssl", *args], cwd=d, check=True, capture_output=True, timeout=60)


def make_ca(d, name):
    openssl(d, "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
            "-nodes", "-keyout", f"{name}.key", "-out", f"{name}.pem", "-days", "2",
            "-subj", f"/CN=frametree python test {name}")


def make_leaf(d, name, ca, cn, extensions):
    openssl(d, "req", "-new", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
            "-nodes", "-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj", f"/CN={cn}")
    with open(os.path.join(d, f"{name}.ext"), "w") as f:
        f.write("basicConstraints=CA:FALSE\n" + extensions)
    openssl(d, "x509", "-req", "-in", f"{name}.csr", "-CA", f"{ca}.pem", "-CAkey", f"{ca}.key",
            "-CAcreateserial", "-out", f"{name}.pem", "-days", "2", "-extfile", f"{name}.ext")


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    d = str(tmp_path_factory.mktemp("pki"))
    make_ca(d, "ca")
    make_ca(d, "other_ca")
    make_leaf(d, "server", "ca", "localhost",
              "subjectAltName=DNS:localhost,IP:127.0.0.1\nextendedKeyUsage=serverAuth\n")
    make_leaf(d, "robot1", "ca", "robot1.example",
              "subjectAltName=DNS:robot1.example\nextendedKeyUsage=clientAuth\n")
    lines = [f"sha256:{hashlib.sha256(t.encode()).hexdigest()} {n} {ROLES[n]}"
             for n, t in TOKENS.items()]
    lines.append("x509:robot1.example robot1-cert write robot1/")
    with open(os.path.join(d, "auth.txt"), "w") as f:
        f.write("\n".join(lines) + "\n")
    return lambda name: os.path.join(d, name)


def tls_flags(pki, mtls=False):
    flags = [f"--tls_cert={pki('server.pem')}", f"--tls_key={pki('server.key')}"]
    if mtls:
        flags.append(f"--tls_client_ca={pki('ca.pem')}")
    return flags


def test_tls_with_the_servers_ca(pki, start_server):
    s = start_server(*tls_flags(pki))
    with frametree.Client(s.address, tls=frametree.Tls(ca=pki("ca.pem"))) as c:
        c.put_static("world", "", Transform())
        c.put_static("base", "world", Transform(translation=(1, 2, 3)))
        assert c.apply(("world", "base"), [[1.0, 0, 0]]).points.tolist() == [[2.0, 2.0, 3.0]]
        assert c.health() == "SERVING"
        with c.watch_tree() as watch:
            assert len(next(watch).changes) == 2
    # The name expected in the certificate may differ from the address's host.
    named = frametree.Tls(ca=pki("ca.pem"), server_name="localhost")
    with frametree.Client(s.address, tls=named) as c:
        assert c.get_frame("base").frame.parent == "world"
    wrong_name = frametree.Tls(ca=pki("ca.pem"), server_name="elsewhere.example")
    with frametree.Client(s.address, tls=wrong_name, timeout=3) as c:
        with pytest.raises(errors.Unavailable):
            c.get_frame("base")
    # Plaintext to a TLS port, TLS trusting another CA or the default roots: no connection.
    for tls in (None, frametree.Tls(ca=pki("other_ca.pem")), True):
        with frametree.Client(s.address, tls=tls, timeout=3) as c:
            with pytest.raises(errors.Unavailable):
                c.get_frame("base")


def test_mtls_identity_and_prefixes(pki, start_server):
    s = start_server(*tls_flags(pki, mtls=True), f"--auth_file={pki('auth.txt')}")
    ca = pki("ca.pem")
    with frametree.Client(s.address, tls=frametree.Tls(ca=ca), token=TOKENS["admin"]) as admin:
        # Without a client certificate the handshake fails, token or not.
        with pytest.raises(errors.Unavailable):
            admin.health(timeout=3)
    robot_tls = frametree.Tls(ca=ca, cert=pki("robot1.pem"), key=pki("robot1.key"))
    with frametree.Client(s.address, tls=robot_tls, token=TOKENS["admin"]) as admin:
        admin.put_static("world", "", Transform())
    with frametree.Client(s.address, tls=robot_tls) as robot:
        robot.put_static("robot1/base", "world", Transform())
        assert robot.get_frame("robot1/base").frame.authority == "robot1-cert"
        with pytest.raises(errors.PermissionDenied) as info:
            robot.put_static("robot2/base", "world", Transform())
        assert info.value.detail.frame == "robot2/base"


def test_tokens_roles_and_prefixes(pki, start_server):
    s = start_server(f"--auth_file={pki('auth.txt')}")
    with frametree.Client(s.address, token=TOKENS["admin"]) as admin:
        admin.put_static("world", "", Transform())
        assert admin.stats().frames == 1
    with frametree.Client(s.address, token=TOKENS["robot1"], authority="ignored") as robot:
        robot.put_static("robot1/base", "world", Transform(translation=(1, 0, 0)))
        # An authenticated write records the credential's name, not the client's authority.
        assert robot.get_frame("robot1/base").frame.authority == "robot1"
        with pytest.raises(errors.PermissionDenied) as info:
            robot.put_static("robot2/base", "world", Transform())
        d = info.value.detail
        assert d.frame == "robot2/base" and d.field == "operations[0].upsert.name"
        assert "robot1" in d.message and "robot1/" in d.message
    with frametree.Client(s.address, token=TOKENS["reader"]) as reader:
        assert reader.lookup("world", "robot1/base").transform.isclose(
            Transform(translation=(1, 0, 0)))
        with pytest.raises(errors.PermissionDenied) as info:
            reader.put_static("robot1/x", "world", Transform())
        assert "role write" in info.value.message and "role read" in info.value.message
        with pytest.raises(errors.PermissionDenied):
            reader.stats()
        with reader.watch_tree() as watch:  # the token rides on watch streams too
            assert next(watch).snapshot
    for token in (None, "not-a-token"):
        with frametree.Client(s.address, token=token) as c:
            with pytest.raises(errors.Unauthenticated):
                c.get_frame("world")
            with pytest.raises(errors.Unauthenticated):
                next(c.watch_tree())
            assert c.health() == "SERVING"  # health needs no credentials
    assert not any(t in s.log_text() for t in TOKENS.values())
