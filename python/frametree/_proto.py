"""The wire messages the client speaks, generated into ``frametree/v1/`` when the package is
built or installed (python/gen_protos.py):

* ``pb``, ``pb_grpc``: frametree.v1 (proto/frametree/v1/frametree.proto);
* ``Status``: google.rpc.Status, the envelope of the ``grpc-status-details-bin`` trailer
  (proto/google/rpc/status.proto);
* ``HealthCheckRequest``, ``HealthCheckResponse``: grpc.health.v1 (Debian's grpc-proto).
"""

from __future__ import annotations

from typing import Any

from .v1 import frametree_pb2, frametree_pb2_grpc, health_pb2, status_pb2

# The generated modules have no type stubs: typed as Any for the checker.
pb: Any = frametree_pb2
pb_grpc: Any = frametree_pb2_grpc
_status: Any = status_pb2
_health: Any = health_pb2

__all__ = ["pb", "pb_grpc", "Status", "HealthCheckRequest", "HealthCheckResponse",
           "HEALTH_CHECK_METHOD", "SERVING_STATUS_NAMES", "ERROR_DETAIL_TYPE",
           "STATUS_DETAILS_KEY"]

# The trailer holding a serialized google.rpc.Status.
STATUS_DETAILS_KEY = "grpc-status-details-bin"
# The full name of the message the Status details hold.
ERROR_DETAIL_TYPE = "frametree.v1.ErrorDetail"
HEALTH_CHECK_METHOD = "/grpc.health.v1.Health/Check"

Status: Any = _status.Status
HealthCheckRequest: Any = _health.HealthCheckRequest
HealthCheckResponse: Any = _health.HealthCheckResponse
# Serving status number -> name ("SERVING", ...).
SERVING_STATUS_NAMES = {
    v.number: v.name for v in HealthCheckResponse.DESCRIPTOR.enum_types_by_name[
        "ServingStatus"].values
}
