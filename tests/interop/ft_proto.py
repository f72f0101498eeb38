"""Python stubs for frametree.v1, generated at import time from the repo's .proto files with
Debian's protoc (protobuf-compiler, 3.21: it reads proto3 `optional`, which the protoc bundled
in python3-grpc-tools 1.14 does not) and grpc_python_plugin (protobuf-compiler-grpc), into a
temporary directory."""

import atexit
import os
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
PROTO_DIR = os.path.join(HERE, "..", "..", "proto")
HEALTH_DIR = "/usr/share/grpc-proto"
PROTOC = "/usr/bin/protoc"
GRPC_PYTHON_PLUGIN = "/usr/bin/grpc_python_plugin"


def _generate():
    out = tempfile.mkdtemp(prefix="frametree-py-")
    atexit.register(shutil.rmtree, out, True)
    # The well-known types (timestamp, duration, wrappers, any) come with libprotobuf-dev.
    includes = [PROTO_DIR, HEALTH_DIR, "/usr/include"]
    args = [PROTOC] + [f"-I{d}" for d in includes] + [
        f"--plugin=protoc-gen-grpc_python={GRPC_PYTHON_PLUGIN}",
        f"--python_out={out}", f"--grpc_python_out={out}",
        "frametree/v1/frametree.proto", "google/rpc/status.proto"]
    result = subprocess.run(args, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError("protoc failed on the repo's protos: " + result.stderr)
    sys.path.insert(0, out)
    return out


OUT_DIR = _generate()

from frametree.v1 import frametree_pb2 as pb  # noqa: E402,F401
from frametree.v1 import frametree_pb2_grpc as pb_grpc  # noqa: E402,F401
from google.rpc import status_pb2  # noqa: E402,F401


def error_detail(rpc_error):
    """The frametree.v1.ErrorDetail inside the google.rpc.Status trailer of an RpcError."""
    for key, value in rpc_error.trailing_metadata() or ():
        if key == "grpc-status-details-bin":
            status = status_pb2.Status.FromString(value)
            detail = pb.ErrorDetail()
            if status.details and status.details[0].Unpack(detail):
                return detail
    return None


def timestamp(ns):
    """int64 nanoseconds -> Timestamp (floor seconds, 0 <= nanos < 1e9)."""
    t = pb.google_dot_protobuf_dot_timestamp__pb2.Timestamp()
    t.seconds, t.nanos = divmod(ns, 1_000_000_000)
    return t


def timestamp_ns(t):
    return t.seconds * 1_000_000_000 + t.nanos


def pose(q_xyzw, t_xyz):
    """A TransformInput from scipy-order [x, y, z, w] and a translation."""
    x, y, z, w = q_xyzw
    return pb.TransformInput(rotation_translation=pb.RotationTranslation(
        rotation=pb.Quaternion(w=w, x=x, y=y, z=z),
        translation=pb.Vector3(x=t_xyz[0], y=t_xyz[1], z=t_xyz[2])))


def list_all(stub, timeout, **request):
    """Every page of one ListFrames listing (`request`: root, at_revision), merged into one
    ListFramesResponse: the listing's revision and total_size, every frame in order."""
    whole = pb.ListFramesResponse()
    token = ""
    while True:
        page = stub.ListFrames(pb.ListFramesRequest(page_token=token, **request), timeout=timeout)
        if token and page.revision != whole.revision:
            raise AssertionError(f"a page read revision {page.revision}, the first {whole.revision}")
        whole.revision, whole.total_size = page.revision, page.total_size
        whole.frames.extend(page.frames)
        token = page.next_page_token
        if not token:
            return whole
