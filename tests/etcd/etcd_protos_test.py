"""Checks proto/etcd against etcd 3.4's own .proto files, field by field.

frametree declares the subset of etcd's API it uses (proto/etcd/rpc.proto, kv.proto), written
from etcd's API reference. This test compiles that subset and etcd's own rpc.proto (fetched by
scripts/fetch-etcd-protos from Debian's golang-etcd-server-dev) with protoc, and requires, for
every message, enum and service frametree declares: the same full name in etcd's protos; every
field with etcd's number, name, type, label, message/enum type and oneof; every enum value with
etcd's number; every method with etcd's request and response types and streaming. Fields etcd
has and frametree leaves out are allowed (protobuf skips them on the wire) and are counted.

Environment: FRAMETREE_SOURCE_DIR (the repository), FRAMETREE_ETCD_PROTO_DIR (etcd's protos;
default /usr/local/share/frametree/etcd-protos). Exits 77 (ctest: skipped) when that directory
does not hold them.
"""

import os
import subprocess
import sys
import tempfile
import unittest

from google.protobuf import descriptor_pb2

SOURCE_DIR = os.environ.get(
    "FRAMETREE_SOURCE_DIR",
    os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..")))
ETCD_DIR = os.environ.get("FRAMETREE_ETCD_PROTO_DIR",
                          "/usr/local/share/frametree/etcd-protos")
ETCD_RPC = "etcd/etcdserver/etcdserverpb/rpc.proto"
OUR_RPC = "etcd/rpc.proto"
PACKAGES = ("etcdserverpb", "mvccpb")


def compile_set(include_dirs, proto):
    """Runs protoc and returns the FileDescriptorSet of proto and its imports."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "set.pb")
        args = ["protoc", "--include_imports", "--descriptor_set_out=" + out]
        args += ["-I" + d for d in include_dirs] + [proto]
        subprocess.run(args, check=True, capture_output=True, text=True)
        fds = descriptor_pb2.FileDescriptorSet()
        with open(out, "rb") as f:
            fds.ParseFromString(f.read())
        return fds


def index(fds):
    """Maps full names to message, enum and service descriptors of the etcd packages."""
    messages, enums, services = {}, {}, {}

    def add_message(prefix, m):
        name = prefix + "." + m.name
        messages[name] = m
        for nested in m.nested_type:
            add_message(name, nested)
        for e in m.enum_type:
            enums[name + "." + e.name] = e

    for f in fds.file:
        if f.package not in PACKAGES:
            continue
        for m in f.message_type:
            add_message("." + f.package, m)
        for e in f.enum_type:
            enums["." + f.package + "." + e.name] = e
        for s in f.service:
            services["." + f.package + "." + s.name] = s
    return messages, enums, services


def oneof_name(message, field):
    if not field.HasField("oneof_index") or field.proto3_optional:
        return None
    return message.oneof_decl[field.oneof_index].name


class EtcdProtosTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.ours = index(compile_set([os.path.join(SOURCE_DIR, "proto")], OUR_RPC))
        cls.real = index(compile_set([ETCD_DIR, "/usr/include"], ETCD_RPC))

    def test_declares_something(self):
        # Guards the test itself: an empty index would make every other check pass.
        messages, enums, services = self.ours
        self.assertGreater(len(messages), 20)
        self.assertIn(".etcdserverpb.TxnRequest", messages)
        self.assertIn(".mvccpb.KeyValue", messages)
        self.assertEqual({".etcdserverpb.KV", ".etcdserverpb.Watch", ".etcdserverpb.Lease",
                          ".etcdserverpb.Maintenance", ".etcdserverpb.Cluster"}, set(services))

    def test_messages_match_etcd(self):
        ours, real = self.ours[0], self.real[0]
        omitted = 0
        for name, m in sorted(ours.items()):
            with self.subTest(message=name):
                self.assertIn(name, real, f"{name}: no message of that name in etcd's protos")
                r = real[name]
                real_fields = {f.number: f for f in r.field}
                for f in m.field:
                    where = f"{name}.{f.name} (field {f.number})"
                    self.assertIn(f.number, real_fields, f"{where}: etcd has no field {f.number}")
                    g = real_fields[f.number]
                    self.assertEqual(g.name, f.name, f"{where}: etcd names it {g.name}")
                    self.assertEqual(
                        descriptor_pb2.FieldDescriptorProto.Type.Name(g.type),
                        descriptor_pb2.FieldDescriptorProto.Type.Name(f.type), f"{where}: type")
                    self.assertEqual(g.label, f.label, f"{where}: label (repeated or not)")
                    self.assertEqual(g.type_name, f.type_name, f"{where}: message or enum type")
                    self.assertEqual(oneof_name(r, g), oneof_name(m, f), f"{where}: oneof")
                omitted += len(r.field) - len(m.field)
        print(f"\n{len(ours)} messages checked; {omitted} etcd fields not declared by frametree",
              file=sys.stderr)

    def test_enums_match_etcd(self):
        ours, real = self.ours[1], self.real[1]
        self.assertTrue(ours)
        for name, e in sorted(ours.items()):
            with self.subTest(enum=name):
                self.assertIn(name, real, f"{name}: no enum of that name in etcd's protos")
                real_values = {v.name: v.number for v in real[name].value}
                for v in e.value:
                    self.assertEqual(real_values.get(v.name), v.number,
                                     f"{name}.{v.name}: etcd's number is "
                                     f"{real_values.get(v.name)}")

    def test_services_match_etcd(self):
        ours, real = self.ours[2], self.real[2]
        for name, s in sorted(ours.items()):
            with self.subTest(service=name):
                self.assertIn(name, real, f"{name}: no service of that name in etcd's protos")
                real_methods = {m.name: m for m in real[name].method}
                for m in s.method:
                    where = f"{name}/{m.name}"
                    self.assertIn(m.name, real_methods, f"{where}: etcd has no such method")
                    g = real_methods[m.name]
                    self.assertEqual((g.input_type, g.output_type), (m.input_type, m.output_type),
                                     f"{where}: request/response types")
                    self.assertEqual((g.client_streaming, g.server_streaming),
                                     (m.client_streaming, m.server_streaming),
                                     f"{where}: streaming")


if __name__ == "__main__":
    if not os.path.isfile(os.path.join(ETCD_DIR, ETCD_RPC)):
        print(f"etcd's protos are not in {ETCD_DIR}: run scripts/fetch-etcd-protos "
              "(scripts/install-deps.sh test does); skipped", file=sys.stderr)
        sys.exit(77)
    unittest.main(verbosity=2)
