#!/usr/bin/env python3
"""The scale workload's stock-client listing: Debian's grpcio with its default channel options
(a 4 MiB receive limit), ListFrames page by page until next_page_token is empty, every page of
the first page's revision. Prints one JSON line: frames, pages, seconds, largest reply (bytes),
or an error (exit 1).

  /usr/bin/python3 bench/load/grpcio_list.py --address=127.0.0.1:PORT --frames=N
"""
import argparse
import json
import os
import sys
import time

import grpc

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..",
                                "tests", "interop"))
from ft_proto import pb, pb_grpc  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--address", required=True)
    ap.add_argument("--frames", type=int, required=True, help="the frames the listing must hold")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds for the whole listing")
    a = ap.parse_args()
    channel = grpc.insecure_channel(a.address)  # the default limits, deliberately
    stub = pb_grpc.FrameTreeStub(channel)
    t0 = time.monotonic()
    frames = pages = largest = 0
    revision = None
    token = ""
    try:
        while True:
            left = a.timeout - (time.monotonic() - t0)
            page = stub.ListFrames(pb.ListFramesRequest(page_token=token), timeout=max(left, 0.001))
            if revision is not None and page.revision != revision:
                raise RuntimeError(f"page {pages + 1} read revision {page.revision}, "
                                   f"page 1 {revision}")
            revision = page.revision
            pages += 1
            frames += len(page.frames)
            largest = max(largest, page.ByteSize())
            token = page.next_page_token
            if not token:
                break
    except (grpc.RpcError, RuntimeError) as e:
        what = f"{e.code().name}: {e.details()}" if isinstance(e, grpc.RpcError) else str(e)
        print(json.dumps({"error": f"after {pages} pages: {what}"}))
        return 1
    seconds = time.monotonic() - t0
    if frames != a.frames:
        print(json.dumps({"error": f"listed {frames} frames of {a.frames}"}))
        return 1
    print(json.dumps({"frames": frames, "pages": pages, "seconds": seconds,
                      "largest_reply_bytes": largest}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
