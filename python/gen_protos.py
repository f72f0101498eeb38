"""Generates the Python stubs of frametree's protos into <out>/frametree/v1/ with Debian's
protoc (3.21, which reads proto3 `optional`) and grpc_python_plugin:

  frametree_pb2.py, frametree_pb2_grpc.py   proto/frametree/v1/frametree.proto
  status_pb2.py                             proto/google/rpc/status.proto (google.rpc.Status,
                                            the grpc-status-details-bin trailer)
  health_pb2.py, health_pb2_grpc.py         grpc/health/v1/health.proto (Debian's grpc-proto)

The last two are moved from their proto paths (google/rpc/, grpc/health/v1/) into the package,
so that installing frametree adds no top-level `google.rpc` or `grpc.health` module that could
shadow another package's; their imports are rewritten to match.

  gen_protos.py --out DIR --proto-dir DIR [--health-dir DIR] [--protoc P] [--plugin P]
"""

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--proto-dir", required=True)
    ap.add_argument("--health-dir", default="/usr/share/grpc-proto")
    ap.add_argument("--protoc", default="/usr/bin/protoc")
    ap.add_argument("--plugin", default="/usr/bin/grpc_python_plugin")
    args = ap.parse_args()

    dest = os.path.join(args.out, "frametree", "v1")
    os.makedirs(dest, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="frametree-protos-") as tmp:
        # The well-known types (timestamp, duration, wrappers, any) come with libprotobuf-dev.
        cmd = [args.protoc, f"-I{args.proto_dir}", f"-I{args.health_dir}", "-I/usr/include",
               f"--plugin=protoc-gen-grpc_python={args.plugin}",
               f"--python_out={tmp}", f"--grpc_python_out={tmp}",
               "frametree/v1/frametree.proto", "google/rpc/status.proto",
               "grpc/health/v1/health.proto"]
        result = subprocess.run(cmd, capture_output=True, text=True)
        if result.returncode != 0:
            sys.exit("gen_protos.py: protoc failed: " + result.stderr)
        moves = {
            "frametree/v1/frametree_pb2.py": "frametree_pb2.py",
            "frametree/v1/frametree_pb2_grpc.py": "frametree_pb2_grpc.py",
            "google/rpc/status_pb2.py": "status_pb2.py",
            "grpc/health/v1/health_pb2.py": "health_pb2.py",
            "grpc/health/v1/health_pb2_grpc.py": "health_pb2_grpc.py",
        }
        for src, name in moves.items():
            with open(os.path.join(tmp, src), encoding="utf-8") as f:
                text = f.read()
            text = re.sub(r"^from grpc\.health\.v1 import health_pb2",
                          "from frametree.v1 import health_pb2", text, flags=re.M)
            out_path = os.path.join(dest, name)
            # Rewrite only when the content changed, so that builds stay incremental.
            old = None
            if os.path.exists(out_path):
                with open(out_path, encoding="utf-8") as f:
                    old = f.read()
            if old != text:
                with open(out_path + ".tmp", "w", encoding="utf-8") as f:
                    f.write(text)
                os.replace(out_path + ".tmp", out_path)
        init = os.path.join(dest, "__init__.py")
        if not os.path.exists(init):
            with open(init, "w", encoding="utf-8") as f:
                f.write('"""Generated Protobuf and gRPC stubs of frametree.v1 (not edited)."""\n')
    shutil.rmtree(os.path.join(dest, "__pycache__"), ignore_errors=True)


if __name__ == "__main__":
    main()
