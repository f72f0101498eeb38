"""frametree: a shared, named tree of coordinate frames, from Python.

* :class:`Client`: a typed client of a frametree server (writes, lookups, compose, apply on
  numpy arrays, watch iterators, stats, health); :class:`Tls` for TLS settings.
* :class:`Transform`: a rigid transform (a unit dual quaternion inside), numpy in and out.
* :class:`Mirror`: an in-process copy of a server's tree that answers lookups with the C++
  engine.
* :class:`Batch`: an atomic batch of writes; :class:`Query`: a lookup for batch reads.
* :mod:`frametree.errors`: one exception class per gRPC status, with the server's ErrorDetail.
* :mod:`frametree.results`: the result types; :mod:`frametree.times`: time conversions.
* :mod:`frametree.core`: the C++ core's math (pybind11).

Conventions (docs/conventions.md): ``X_AB`` is the pose of frame B in frame A and maps
coordinates in B to A (p_A = X_AB · p_B); composition reads left to right, X_AC = X_AB @ X_BC;
quaternions are Hamilton's, and their components are named (w, x, y, z) wherever order
matters. Times are int nanoseconds since the Unix epoch (datetime and numpy.datetime64 are
accepted too).
"""

from typing import Any

from . import core, errors, results, times
from .batch import Batch
from .client import Client, RetryPolicy, Tls
from .errors import (Aborted, AlreadyExists, Cancelled, DataLoss, DeadlineExceeded, ErrorDetail,
                     FailedPrecondition, FrametreeError, Internal, InvalidArgument, NotFound,
                     OutOfRange, PermissionDenied, ResourceExhausted, Unauthenticated,
                     Unavailable, Unimplemented, Unknown)
from .results import (ApplyResult, DeleteResult, FrameAt, FrameInfo, FrameList,
                      LookupBatchResult, LookupResult, MethodStats, Query, Sample, ServerStats,
                      TransformEvent, TransformResult, TreeChange, TreeEvent, WriteResult)
from .transform import Transform
from .watch import TransformWatch, TreeWatch

__version__ = "0.1.0"

__all__ = [
    "__version__", "core", "errors", "results", "times",
    "Client", "Tls", "RetryPolicy", "Transform", "Mirror", "MirrorStatus", "Batch", "Query",
    "TreeWatch", "TransformWatch",
    "ApplyResult", "DeleteResult", "FrameAt", "FrameInfo", "FrameList", "LookupBatchResult",
    "LookupResult", "MethodStats", "Sample", "ServerStats", "TransformEvent",
    "TransformResult", "TreeChange", "TreeEvent", "WriteResult",
    "ErrorDetail", "FrametreeError", "Aborted", "AlreadyExists", "Cancelled", "DataLoss",
    "DeadlineExceeded", "FailedPrecondition", "Internal", "InvalidArgument", "NotFound",
    "OutOfRange", "PermissionDenied", "ResourceExhausted", "Unauthenticated", "Unavailable",
    "Unimplemented", "Unknown",
]


def __getattr__(name: str) -> Any:
    # The Mirror links the C++ client library; it is loaded on first use.
    if name in ("Mirror", "MirrorStatus"):
        from . import mirror
        return getattr(mirror, name)
    raise AttributeError(f"module 'frametree' has no attribute {name!r}")


def __dir__() -> list:
    return sorted(set(globals()) | {"Mirror", "MirrorStatus"})
