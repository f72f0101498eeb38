"""Exceptions of the frametree package, one class per gRPC status the API documents.

Every error a server sends carries a ``google.rpc.Status`` in the ``grpc-status-details-bin``
trailer whose details hold one ``frametree.v1.ErrorDetail``; the client parses it into
:class:`ErrorDetail` (the frame, edge and request field at fault, the available time range and
the time asked, the revision) and raises the subclass of :class:`FrametreeError` for the code::

    try:
        client.lookup("world", "camera", time=t)
    except frametree.errors.OutOfRange as e:
        print(e.detail.edge, e.detail.available_from_ns, e.detail.available_until_ns)

Errors that gRPC raises itself before the server's code runs (an unreachable server, an
oversized message) have ``detail = None``. :class:`InvalidArgument` is also a ``ValueError`` and
:class:`NotFound` a ``LookupError``, so code written against the builtins catches them too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, Optional, Sequence, Tuple, Type

import grpc

from ._proto import ERROR_DETAIL_TYPE, STATUS_DETAILS_KEY, Status, pb

__all__ = [
    "ErrorDetail", "FrametreeError", "InvalidArgument", "NotFound", "AlreadyExists",
    "FailedPrecondition", "OutOfRange", "Aborted", "Unavailable", "DeadlineExceeded",
    "PermissionDenied", "Unauthenticated", "ResourceExhausted", "Cancelled", "Internal",
    "Unknown", "Unimplemented", "DataLoss", "from_status", "from_detail", "from_rpc_error",
    "status_code",
]

_CODES: Dict[int, grpc.StatusCode] = {c.value[0]: c for c in grpc.StatusCode}


def status_code(code: int) -> grpc.StatusCode:
    """The grpc.StatusCode of a numeric code (UNKNOWN for a number gRPC does not define)."""
    return _CODES.get(int(code), grpc.StatusCode.UNKNOWN)


def _ts_ns(message: Any, field: str) -> Optional[int]:
    if not message.HasField(field):
        return None
    t = getattr(message, field)
    return t.seconds * 1_000_000_000 + t.nanos


@dataclass(frozen=True, slots=True)
class ErrorDetail:
    """The server's machine-readable account of an error (frametree.v1.ErrorDetail).

    Strings the server left empty are ``""``; times it left unset are ``None``.
    """

    code: grpc.StatusCode
    message: str
    #: The frame the error is about (for an unknown parent: the parent).
    frame: str = ""
    #: The edge (named by its child frame), e.g. the one a time is out of range of.
    edge: str = ""
    #: The request field at fault as the wire names it, e.g. ``"lookups[3].time"``.
    field: str = ""
    #: OUT_OF_RANGE in time: the edge's available interval and the time asked (ns).
    available_from_ns: Optional[int] = None
    available_until_ns: Optional[int] = None
    requested_time_ns: Optional[int] = None
    #: The revision current when the error happened (ABORTED: the actual revision).
    revision: int = 0

    @classmethod
    def from_proto(cls, detail: Any) -> "ErrorDetail":
        """From a frametree.v1.ErrorDetail message."""
        return cls(code=status_code(detail.code), message=detail.message, frame=detail.frame,
                   edge=detail.edge, field=detail.field,
                   available_from_ns=_ts_ns(detail, "available_from"),
                   available_until_ns=_ts_ns(detail, "available_until"),
                   requested_time_ns=_ts_ns(detail, "requested_time"),
                   revision=detail.revision)


class FrametreeError(Exception):
    """An error of a frametree call: ``code`` (grpc.StatusCode), ``message`` and ``detail``
    (an :class:`ErrorDetail`, or None when the error carries none)."""

    #: The code of the class (a FrametreeError made for an unlisted code keeps its own).
    CODE: grpc.StatusCode = grpc.StatusCode.UNKNOWN

    def __init__(self, message: str, detail: Optional[ErrorDetail] = None,
                 code: Optional[grpc.StatusCode] = None) -> None:
        super().__init__(message)
        self.code: grpc.StatusCode = code if code is not None else type(self).CODE
        self.message: str = message
        self.detail: Optional[ErrorDetail] = detail

    def __str__(self) -> str:
        text = f"{self.code.name}: {self.message}"
        d = self.detail
        if d is not None:
            named = [f"{k}={v!r}" for k, v in (("frame", d.frame), ("edge", d.edge),
                                                ("field", d.field)) if v]
            if named:
                text += f" [{', '.join(named)}]"
        return text

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.message!r}, detail={self.detail!r})"

    def __reduce__(self) -> Tuple[Any, ...]:
        return (_rebuild, (type(self), self.message, self.detail, self.code))


def _rebuild(cls: Type[FrametreeError], message: str, detail: Optional[ErrorDetail],
             code: grpc.StatusCode) -> FrametreeError:
    return cls(message, detail, code)


class InvalidArgument(FrametreeError, ValueError):
    """INVALID_ARGUMENT: a malformed request (bad name, quaternion, time, page token...)."""
    CODE = grpc.StatusCode.INVALID_ARGUMENT


class NotFound(FrametreeError, LookupError):
    """NOT_FOUND: an unknown frame (``detail.frame`` names it, ``detail.field`` the field)."""
    CODE = grpc.StatusCode.NOT_FOUND


class AlreadyExists(FrametreeError):
    """ALREADY_EXISTS."""
    CODE = grpc.StatusCode.ALREADY_EXISTS


class FailedPrecondition(FrametreeError):
    """FAILED_PRECONDITION: frames in different trees, a cycle, deleting a frame with
    children without ``recursive``."""
    CODE = grpc.StatusCode.FAILED_PRECONDITION


class OutOfRange(FrametreeError):
    """OUT_OF_RANGE: a time outside an edge's history (``detail.edge``, ``available_from_ns``,
    ``available_until_ns``, ``requested_time_ns``) or a revision no longer retained."""
    CODE = grpc.StatusCode.OUT_OF_RANGE


class Aborted(FrametreeError):
    """ABORTED: an ``expected_revision`` mismatch (``detail.revision`` is the actual one)."""
    CODE = grpc.StatusCode.ABORTED


class Unavailable(FrametreeError):
    """UNAVAILABLE: the server is unreachable or shutting down."""
    CODE = grpc.StatusCode.UNAVAILABLE


class DeadlineExceeded(FrametreeError):
    """DEADLINE_EXCEEDED: the call's timeout passed."""
    CODE = grpc.StatusCode.DEADLINE_EXCEEDED


class PermissionDenied(FrametreeError):
    """PERMISSION_DENIED: a role too low for the call, or a frame outside the credential's
    prefixes."""
    CODE = grpc.StatusCode.PERMISSION_DENIED


class Unauthenticated(FrametreeError):
    """UNAUTHENTICATED: no, or unknown, credentials on a server with an auth file."""
    CODE = grpc.StatusCode.UNAUTHENTICATED


class ResourceExhausted(FrametreeError):
    """RESOURCE_EXHAUSTED: batch, frame-count, watcher or message-size limits."""
    CODE = grpc.StatusCode.RESOURCE_EXHAUSTED


class Cancelled(FrametreeError):
    """CANCELLED: the call was cancelled."""
    CODE = grpc.StatusCode.CANCELLED


class Internal(FrametreeError):
    """INTERNAL: a server fault, or an answer the client could not read."""
    CODE = grpc.StatusCode.INTERNAL


class Unknown(FrametreeError):
    """UNKNOWN."""
    CODE = grpc.StatusCode.UNKNOWN


class Unimplemented(FrametreeError):
    """UNIMPLEMENTED: the server does not know the method."""
    CODE = grpc.StatusCode.UNIMPLEMENTED


class DataLoss(FrametreeError):
    """DATA_LOSS."""
    CODE = grpc.StatusCode.DATA_LOSS


_CLASSES: Dict[grpc.StatusCode, Type[FrametreeError]] = {
    cls.CODE: cls for cls in (
        InvalidArgument, NotFound, AlreadyExists, FailedPrecondition, OutOfRange, Aborted,
        Unavailable, DeadlineExceeded, PermissionDenied, Unauthenticated, ResourceExhausted,
        Cancelled, Internal, Unknown, Unimplemented, DataLoss)
}


def _make(code: grpc.StatusCode, message: str, detail: Optional[ErrorDetail]) -> FrametreeError:
    cls = _CLASSES.get(code, FrametreeError)
    return cls(message, detail, code)


def from_status(code: int, message: str, detail: Optional[bytes]) -> FrametreeError:
    """The exception for a status: `code` the numeric gRPC code, `detail` a serialized
    frametree.v1.ErrorDetail (or None / empty). Raises ValueError for code 0 (OK is no error)
    and for detail bytes that do not parse."""
    if int(code) == 0:
        raise ValueError("from_status: code 0 (OK) is not an error")
    parsed: Optional[ErrorDetail] = None
    if detail:
        parsed = ErrorDetail.from_proto(pb.ErrorDetail.FromString(bytes(detail)))
    return _make(status_code(code), message, parsed)


def from_detail(detail: Any) -> FrametreeError:
    """The exception for a frametree.v1.ErrorDetail message (e.g. one lookup's error in a
    LookupBatch answer, or a WatchTransform event's)."""
    parsed = ErrorDetail.from_proto(detail)
    return _make(parsed.code, parsed.message, parsed)


def _detail_from_trailers(trailers: Optional[Sequence[Tuple[str, Any]]]) -> Optional[ErrorDetail]:
    for key, value in trailers or ():
        if key != STATUS_DETAILS_KEY:
            continue
        try:
            status = Status.FromString(value)
            for any_detail in status.details:
                if any_detail.type_url.rsplit("/", 1)[-1] == ERROR_DETAIL_TYPE:
                    return ErrorDetail.from_proto(pb.ErrorDetail.FromString(any_detail.value))
        except Exception:  # a damaged trailer: the error itself still stands
            return None
    return None


def from_rpc_error(error: grpc.RpcError) -> FrametreeError:
    """The exception for a failed grpc call (a grpc.RpcError that is also a grpc.Call)."""
    code = error.code() if hasattr(error, "code") else grpc.StatusCode.UNKNOWN
    message = error.details() if hasattr(error, "details") else str(error)
    trailers = error.trailing_metadata() if hasattr(error, "trailing_metadata") else None
    if code is None:
        code = grpc.StatusCode.UNKNOWN
    return _make(code, message or "", _detail_from_trailers(trailers))
