"""`Client`: a typed client of a frametree server over gRPC (Debian's python3-grpcio).

::

    import frametree
    client = frametree.Client("127.0.0.1:50051")        # or $FRAMETREE_SERVER
    client.put_static("camera", "arm", frametree.Transform(translation=(0, 0, 0.1)))
    X_world_camera = client.lookup("world", "camera").transform   # p_world = X · p_camera

One method per RPC of frametree.v1.FrameTree, plus grpc.health.v1's Check. It behaves as the
C++ client (client/client.h): every call has a deadline (the client's ``timeout``, or the
call's own ``timeout=``) that covers its retries; reads that fail with UNAVAILABLE (or a
CANCELLED the server sent while stopping) are retried with exponential backoff (100 ms doubling
to 2 s, ±20 %, at most 5 attempts); writes are never retried (a write whose answer was lost may
have been applied). Errors raise the :mod:`frametree.errors` class of their code with the
server's ErrorDetail. A Client is safe to use from several threads at once.
"""

from __future__ import annotations

import os
import random
import threading
import time as _time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, List, Optional, Sequence, Tuple, Union

import grpc

from . import _wire, errors
from ._proto import (HEALTH_CHECK_METHOD, SERVING_STATUS_NAMES, HealthCheckRequest,
                     HealthCheckResponse, pb, pb_grpc)
from .batch import Batch
from .results import (ApplyResult, DeleteResult, FrameAt, FrameList, LookupBatchResult,
                      LookupResult, MethodStats, ServerStats, TransformResult,
                      WriteResult)
from .times import DurationLike, TimeLike, duration_ns
from .watch import TransformWatch, TreeWatch

__all__ = ["Client", "Tls", "DEFAULT_ADDRESS", "RetryPolicy"]

#: The address used when neither the argument nor $FRAMETREE_SERVER gives one (as the CLI).
DEFAULT_ADDRESS = "127.0.0.1:50051"
#: The CA certificates ``Tls(ca=None)`` trusts when the file exists (Debian's ca-certificates).
SYSTEM_CA_BUNDLE = "/etc/ssl/certs/ca-certificates.crt"
#: The page size list_frames asks for (the server's largest), as the C++ client.
LIST_PAGE_SIZE = 10_000


@dataclass(frozen=True)
class Tls:
    """TLS to the server: ``ca`` (PEM file of the CA certificates to trust; None: the
    system's, /etc/ssl/certs/ca-certificates.crt, else gRPC's default roots), ``cert`` and
    ``key`` (PEM files of a client certificate for mTLS, both or neither) and ``server_name`` (the
    name expected in the server's certificate instead of the address's host)."""

    ca: Optional[str] = None
    cert: Optional[str] = None
    key: Optional[str] = None
    server_name: Optional[str] = None

    def credentials(self) -> grpc.ChannelCredentials:
        """The channel credentials (reads the files)."""
        if (self.cert is None) != (self.key is None):
            raise ValueError("Tls: a client certificate needs both cert and key")

        def read(path: Optional[str], what: str) -> Optional[bytes]:
            if path is None:
                return None
            try:
                with open(path, "rb") as f:
                    return f.read()
            except OSError as e:
                raise FileNotFoundError(f"Tls.{what}: cannot read {path!r}: {e.strerror}") \
                    from None

        roots = read(self.ca, "ca")
        if roots is None and not os.environ.get("GRPC_DEFAULT_SSL_ROOTS_FILE_PATH"):
            # The system's CA certificates (Debian's ca-certificates bundle, with what
            # update-ca-certificates added); without it, gRPC's own roots.
            try:
                with open(SYSTEM_CA_BUNDLE, "rb") as f:
                    roots = f.read()
            except OSError:
                roots = None
        return grpc.ssl_channel_credentials(root_certificates=roots,
                                            private_key=read(self.key, "key"),
                                            certificate_chain=read(self.cert, "cert"))


@dataclass(frozen=True)
class RetryPolicy:
    """Retries of reads that failed with UNAVAILABLE (or CANCELLED by a stopping server):
    ``max_attempts`` in all (1 = no retry, 0 = until the deadline); waits from
    ``initial_backoff`` seconds growing by ``multiplier`` up to ``max_backoff``, spread by
    ±``jitter``. The C++ client's defaults."""

    max_attempts: int = 5
    initial_backoff: float = 0.1
    max_backoff: float = 2.0
    multiplier: float = 2.0
    jitter: float = 0.2


_RETRYABLE = (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.CANCELLED)
# How long a background reconnect probe waits for the server (a later failure starts another).
_PROBE_SECONDS = 10.0
_EMPTY_STATS = pb.GetStatsRequest()


def _jittered(seconds: float, jitter: float) -> float:
    return seconds * random.uniform(1.0 - jitter, 1.0 + jitter) if jitter > 0 else seconds


def _channel_options(tls: Optional[Tls]) -> List[Tuple[str, Any]]:
    # The C++ client's channel settings (client/channel.h): keepalive, a 64 MiB receive limit
    # and a reconnect backoff short enough that a restarted server is found again quickly.
    options: List[Tuple[str, Any]] = [
        ("grpc.keepalive_time_ms", 30_000),
        ("grpc.keepalive_timeout_ms", 10_000),
        ("grpc.max_receive_message_length", 64 << 20),
        ("grpc.max_send_message_length", -1),
        ("grpc.initial_reconnect_backoff_ms", 100),
        ("grpc.max_reconnect_backoff_ms", 2_000),
        ("grpc.min_reconnect_backoff_ms", 20_000),
    ]
    if tls is not None and tls.server_name:
        options.append(("grpc.ssl_target_name_override", tls.server_name))
    return options


class Client:
    """A client of the frametree server at `address` (``"host:port"`` or ``"unix:/path"``).

    ``address`` None: ``$FRAMETREE_SERVER`` if set and not empty, else ``127.0.0.1:50051``
    (as the CLI). ``tls``: None or False for plaintext, True for TLS trusting the system's CA
    certificates, or a :class:`Tls`. ``token``: a bearer token sent as ``authorization:
    Bearer <token>`` with every call. ``timeout``: the default deadline of a call, seconds
    (every method also takes ``timeout=``). ``authority``: recorded as the author of writes
    that name none (a server with an auth file records the credential's name instead).
    Connecting is lazy: the first call reports an unreachable server (``Unavailable``).
    """

    def __init__(self, address: Optional[str] = None, *, tls: Union[None, bool, Tls] = None,
                 token: Optional[str] = None, timeout: float = 10.0,
                 authority: Optional[str] = None,
                 retry: RetryPolicy = RetryPolicy()) -> None:
        if address is None:
            address = os.environ.get("FRAMETREE_SERVER") or DEFAULT_ADDRESS
        if not address:
            raise ValueError("Client: empty server address")
        if tls is True:
            tls = Tls()
        elif tls is False:
            tls = None
        if tls is not None and not isinstance(tls, Tls):
            raise TypeError(f"Client: tls must be None, a bool or a frametree.Tls, "
                            f"not {type(tls).__name__}")
        if timeout is None or timeout <= 0:
            raise ValueError(f"Client: timeout must be a positive number of seconds, "
                             f"not {timeout!r}")
        #: The server's address, as given (or from $FRAMETREE_SERVER).
        self.address: str = address
        #: None (plaintext) or the Tls settings.
        self.tls: Optional[Tls] = tls
        #: The bearer token, or None.
        self.token: Optional[str] = token or None
        #: The default deadline of a call, seconds.
        self.timeout: float = float(timeout)
        #: The authority of writes that name none ("" = none).
        self.authority: str = authority or ""
        #: The retry policy of reads.
        self.retry: RetryPolicy = retry
        self._metadata: Optional[Tuple[Tuple[str, str], ...]] = (
            (("authorization", f"Bearer {self.token}"),) if self.token else None)
        options = _channel_options(tls)
        if tls is None:
            self._channel = grpc.insecure_channel(address, options=options)
        else:
            self._channel = grpc.secure_channel(address, tls.credentials(), options=options)
        self._stub = pb_grpc.FrameTreeStub(self._channel)
        # Apply sends and reads bytes: its packed points and vectors skip protobuf's
        # per-element conversions (see _wire.packed_field, _wire.split_packed).
        self._apply_raw = self._channel.unary_unary("/frametree.v1.FrameTree/Apply")
        self._health = self._channel.unary_unary(
            HEALTH_CHECK_METHOD, request_serializer=HealthCheckRequest.SerializeToString,
            response_deserializer=HealthCheckResponse.FromString)
        self._closed = False
        self._lock = threading.Lock()
        self._probe: Any = None  # the background reconnect probe (_reconnect_soon)

    # ------------------------------------------------------------------------------ lifecycle

    def close(self) -> None:
        """Closes the channel (calls and watches in flight end with CANCELLED)."""
        with self._lock:
            if not self._closed:
                self._closed = True
                if self._probe is not None:
                    self._probe.cancel()
                self._channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"Client({self.address!r}, tls={self.tls!r}, "
                f"token={'set' if self.token else None}, timeout={self.timeout})")

    @property
    def channel(self) -> grpc.Channel:
        """The grpc channel (for what the typed methods do not cover)."""
        return self._channel

    @property
    def stub(self) -> Any:
        """The generated frametree.v1.FrameTree stub on this client's channel."""
        return self._stub

    # ------------------------------------------------------------------------------ calls

    def _call(self, method: Callable[..., Any], request: Any, timeout: Optional[float],
              retry: bool) -> Any:
        """One RPC with the call's deadline and token; reads retried as the C++ client."""
        if timeout is None:
            timeout = self.timeout
        elif not timeout > 0:
            raise ValueError(f"timeout must be a positive number of seconds, not {timeout!r}")
        deadline = _time.monotonic() + timeout
        policy = self.retry
        backoff = policy.initial_backoff
        attempt = 1
        while True:
            try:
                return method(request, timeout=max(deadline - _time.monotonic(), 0.0),
                              metadata=self._metadata)
            except grpc.RpcError as e:
                if (retry and e.code() in _RETRYABLE
                        and (policy.max_attempts <= 0 or attempt < policy.max_attempts)):
                    wait = _jittered(backoff, policy.jitter)
                    if _time.monotonic() + wait < deadline:
                        self._backoff_wait(wait)
                        backoff = min(backoff * policy.multiplier, policy.max_backoff)
                        attempt += 1
                        continue
                if e.code() == grpc.StatusCode.UNAVAILABLE:
                    self._reconnect_soon()
                raise errors.from_rpc_error(e) from None

    def _reconnect_soon(self) -> None:
        """After an UNAVAILABLE that is not retried (a write, the last attempt of a read):
        a wait-for-ready health check in the background, so that the channel tries to connect
        again and the next call finds the server once it is back. (gRPC's pick-first channel
        that failed to connect stays in TRANSIENT_FAILURE, failing calls at once, until a call
        waits for it: without this, a client that only writes would never reconnect after a
        server restart.)"""
        with self._lock:
            if self._closed or (self._probe is not None and not self._probe.done()):
                return
            self._probe = self._health.future(HealthCheckRequest(), timeout=_PROBE_SECONDS,
                                              metadata=self._metadata, wait_for_ready=True)

    def _backoff_wait(self, seconds: float, started: Optional[Callable[[Any], None]] = None,
                      interrupt: Optional[threading.Event] = None) -> None:
        """Waits `seconds` before a retry, ending early once the server answers SERVING.

        The wait is a health check with wait_for_ready: gRPC's pick-first channel (1.51) that
        failed to connect (a refused connection: the server is down) stays in
        TRANSIENT_FAILURE and fails calls at once without trying again until a call waits for
        it, so the wait itself is such a call. `started` receives the call (a future), so that
        a watch's close() can cancel it; setting `interrupt` ends the rest of the wait.
        """
        end = _time.monotonic() + seconds
        probe = self._health.future(HealthCheckRequest(), timeout=seconds,
                                    metadata=self._metadata, wait_for_ready=True)
        if started is not None:
            started(probe)
        try:
            serving = probe.result().status == HealthCheckResponse.SERVING
        except (grpc.RpcError, grpc.FutureCancelledError):
            serving = False
        if not serving:
            remaining = end - _time.monotonic()
            if remaining > 0 and not probe.cancelled():
                if interrupt is not None:
                    interrupt.wait(remaining)
                else:
                    _time.sleep(remaining)

    # ------------------------------------------------------------------------------ writes

    def put_frames(self, batch: Batch, *, timeout: Optional[float] = None) -> WriteResult:
        """Applies `batch` atomically as one new revision (never retried)."""
        if not isinstance(batch, Batch):
            raise TypeError(f"put_frames: expected a frametree.Batch, not {type(batch).__name__}")
        request = batch.to_request(self.authority)
        response = self._call(self._stub.PutFrames, request, timeout, retry=False)
        return WriteResult(revision=response.revision,
                           commit_time_ns=_wire.timestamp_ns(response.commit_time))

    def put_static(self, name: str, parent: str, X_PC: Any, *,
                   expected_revision: Optional[int] = None, authority: Optional[str] = None,
                   timeout: Optional[float] = None) -> WriteResult:
        """Static frame `name` under `parent` (``""``: a root) with pose ``X_PC`` (a Transform
        or 4x4 matrix: p_parent = X_PC · p_name)."""
        batch = Batch(expected_revision=expected_revision, authority=authority)
        return self.put_frames(batch.put_static(name, parent, X_PC), timeout=timeout)

    def put_sample(self, name: str, parent: str, X_PC: Any, stamp: Optional[TimeLike] = None,
                   *, ttl: Optional[DurationLike] = None,
                   history_window: Optional[DurationLike] = None,
                   max_samples: Optional[int] = None, expected_revision: Optional[int] = None,
                   authority: Optional[str] = None,
                   timeout: Optional[float] = None) -> WriteResult:
        """One sample ``X_PC`` of dynamic frame `name` under `parent` at `stamp` (None: the
        server's commit time), with optional time-to-live and history limits."""
        batch = Batch(expected_revision=expected_revision, authority=authority)
        batch.put_sample(name, parent, X_PC, stamp, ttl=ttl, history_window=history_window,
                         max_samples=max_samples)
        return self.put_frames(batch, timeout=timeout)

    def put_samples(self, name: str, parent: Optional[str], stamps: Any, poses: Any, *,
                    ttl: Optional[DurationLike] = None,
                    history_window: Optional[DurationLike] = None,
                    max_samples: Optional[int] = None, expected_revision: Optional[int] = None,
                    authority: Optional[str] = None,
                    timeout: Optional[float] = None) -> WriteResult:
        """Many samples of dynamic frame `name` in one revision: ``poses[i]`` (X_PC) at
        ``stamps[i]``. ``stamps``: times, or a numpy array of datetime64 / int64 ns;
        ``poses``: Transforms, or an ndarray (N, 4, 4) of matrices or (N, 8) of dual
        quaternions (real w, x, y, z, then dual w, x, y, z). ``parent`` None keeps it."""
        batch = Batch(expected_revision=expected_revision, authority=authority)
        batch.put_samples(name, parent, stamps, poses, ttl=ttl, history_window=history_window,
                          max_samples=max_samples)
        return self.put_frames(batch, timeout=timeout)

    def delete(self, names: Union[str, Sequence[str]], *, recursive: bool = False,
               expected_revision: Optional[int] = None, authority: Optional[str] = None,
               timeout: Optional[float] = None) -> DeleteResult:
        """Deletes frames atomically (``recursive``: their subtrees too; a frame with children
        is FailedPrecondition without it). Returns every frame deleted."""
        request = pb.DeleteFramesRequest(
            names=[names] if isinstance(names, str) else list(names), recursive=recursive,
            authority=authority if authority is not None else self.authority)
        if expected_revision is not None:
            request.expected_revision.value = int(expected_revision)
        response = self._call(self._stub.DeleteFrames, request, timeout, retry=False)
        return DeleteResult(revision=response.revision, deleted=list(response.deleted))

    # ------------------------------------------------------------------------------ reads

    def list_frames(self, root: str = "", *, at_revision: int = 0,
                    timeout: Optional[float] = None) -> FrameList:
        """Every frame of the forest (or of `root`'s subtree, root included) at one revision,
        parents before children. Reads every page of the server's listing (each page with the
        call's timeout); a listing whose page token expired meanwhile starts again once."""
        for attempt in range(2):
            request = pb.ListFramesRequest(root=root, at_revision=at_revision,
                                           page_size=LIST_PAGE_SIZE)
            frames: List[Any] = []
            revision = 0
            try:
                while True:
                    page = self._call(self._stub.ListFrames, request, timeout, retry=True)
                    if not request.page_token:
                        revision = page.revision
                    frames.extend(_wire.frame_from_proto(f) for f in page.frames)
                    if not page.next_page_token:
                        return FrameList(revision=revision, frames=frames)
                    request.page_token = page.next_page_token
            except errors.InvalidArgument as e:
                expired = (e.detail is not None and e.detail.field == "page_token"
                           and bool(request.page_token))
                if not expired or attempt > 0 or at_revision != 0:
                    raise
        raise AssertionError("unreachable")  # pragma: no cover

    def get_frame(self, name: str, *, at_revision: int = 0,
                  timeout: Optional[float] = None) -> FrameAt:
        """One frame as stored (at `at_revision`; 0 = the newest)."""
        response = self._call(self._stub.GetFrame,
                              pb.GetFrameRequest(name=name, at_revision=at_revision),
                              timeout, retry=True)
        return FrameAt(revision=response.revision, frame=_wire.frame_from_proto(response.frame))

    def lookup(self, target: str, source: str, time: Union[None, str, TimeLike] = None, *,
               interpolation: str = "sclerp", include_path: bool = False, at_revision: int = 0,
               fixed_frame: Optional[str] = None, source_time: Optional[TimeLike] = None,
               timeout: Optional[float] = None) -> LookupResult:
        """``X_target_source`` (p_target = X · p_source), as tf2's lookupTransform.

        ``time``: None (each dynamic edge at its newest sample), ``"latest_common"`` (the
        newest time every dynamic edge on the path covers) or a time (int ns, datetime,
        numpy.datetime64: every dynamic edge interpolated there with ``interpolation``,
        ``"sclerp"`` or ``"slerp_lerp"``). Time travel: `target` at `time`, `source` at
        ``source_time``, through ``fixed_frame``. Raises NotFound, FailedPrecondition
        (different trees), OutOfRange (a time outside an edge's history: ``detail.edge`` and
        the available range), ...
        """
        request, source_ns = _wire.lookup_request(target, source, time, interpolation,
                                                  include_path, fixed_frame, source_time,
                                                  at_revision)
        response = self._call(self._stub.Lookup, request, timeout, retry=True)
        return _wire.lookup_result(response, source_ns)

    def lookup_batch(self, queries: Iterable[Any], *, at_revision: int = 0,
                     timeout: Optional[float] = None) -> LookupBatchResult:
        """Many lookups against one snapshot. `queries`: :class:`Query` objects or tuples
        ``(target, source)`` / ``(target, source, time)``. Each result is a LookupResult or
        that lookup's own error (a FrametreeError, returned, not raised)."""
        requests, sources = [], []
        for i, q in enumerate(queries):
            request, source_ns = _wire.query_request(q, f"queries[{i}]")
            requests.append(request)
            sources.append(source_ns)
        response = self._call(self._stub.LookupBatch,
                              pb.LookupBatchRequest(lookups=requests, at_revision=at_revision),
                              timeout, retry=True)
        if len(response.results) != len(requests):
            raise errors.Internal(f"LookupBatch: {len(response.results)} results for "
                                  f"{len(requests)} lookups")
        results: List[Any] = []
        for r, source_ns in zip(response.results, sources):
            if r.HasField("error"):
                results.append(errors.from_detail(r.error))
            else:
                results.append(_wire.lookup_result(r.response, source_ns))
        return LookupBatchResult(revision=response.revision, results=results)

    def compose(self, terms: Iterable[Any], *, at_revision: int = 0,
                timeout: Optional[float] = None) -> TransformResult:
        """The product ``terms[0] · terms[1] · …`` (e.g. X_AC = X_AB · X_BC) computed by the
        server. A term: a Transform, a Query (or lookup tuple), or ``(term, invert)`` with
        ``invert`` a bool (the term's inverse)."""
        request = pb.ComposeRequest(
            terms=[_wire.compose_term(t, f"terms[{i}]") for i, t in enumerate(terms)],
            at_revision=at_revision)
        response = self._call(self._stub.Compose, request, timeout, retry=True)
        return TransformResult(transform=_wire.transform_from_proto(response.transform),
                               revision=response.revision)

    def apply(self, transform_or_query: Any, points: Any = None, vectors: Any = None,
              poses: Optional[Sequence[Any]] = None, *, at_revision: int = 0,
              timeout: Optional[float] = None) -> ApplyResult:
        """``X_AB`` (a Transform, a Query or lookup tuple, or ``(either, invert)``) applied by
        the server to ``points`` in B (ndarray[N, 3] or (3,): returned as X_AB · p_B),
        ``vectors`` (rotated only: R_AB · v_B) and ``poses`` X_BC (returned as X_AC).

        Points and vectors may be float64, float32 or integer, C or Fortran order; they are
        converted with numpy and sent as packed doubles without a per-point Python loop. The
        result's arrays are float64 (N, 3) (or (3,) for a (3,) input). A wrong shape is a
        ValueError naming the argument and the shape.
        """
        term = _wire.compose_term(transform_or_query, "transform_or_query")
        p, p_single = _wire.triples(points, "points")
        v, v_single = _wire.triples(vectors, "vectors")
        head = pb.ApplyRequest(transform=term, at_revision=at_revision)
        if poses is not None:
            head.poses.extend(_wire.pose_inputs(poses, "poses"))
        n_points = 0 if p is None else len(p)
        n_vectors = 0 if v is None else len(v)
        parts = [head.SerializeToString()]
        if p is not None:
            parts += _wire.packed_field(2, p)
        if v is not None:
            parts += _wire.packed_field(3, v)
        raw = self._call(self._apply_raw, b"".join(parts), timeout, retry=True)
        try:
            (points_A, vectors_A), rest = _wire.split_packed(raw, (1, 2))
            response = pb.ApplyResponse.FromString(rest)
        except ValueError as e:
            raise errors.Internal(f"Apply: the answer does not parse: {e}") from None
        if (points_A.size != 3 * n_points or vectors_A.size != 3 * n_vectors
                or len(response.poses) != len(head.poses)):
            raise errors.Internal("Apply: the server answered a different number of points, "
                                  "vectors or poses than sent")
        points_A = points_A.reshape(3) if p_single else points_A.reshape(n_points, 3)
        vectors_A = vectors_A.reshape(3) if v_single else vectors_A.reshape(n_vectors, 3)
        return ApplyResult(transform=_wire.transform_from_proto(response.transform),
                           points=points_A, vectors=vectors_A,
                           poses=[_wire.transform_from_proto(x) for x in response.poses],
                           revision=response.revision)

    def stats(self, *, timeout: Optional[float] = None) -> ServerStats:
        """The server's counters (GetStats)."""
        r = self._call(self._stub.GetStats, _EMPTY_STATS, timeout, retry=True)
        return ServerStats(
            revision=r.revision, frames=r.frames, samples=r.samples,
            oldest_retained_revision=r.oldest_retained_revision,
            retained_revisions=r.retained_revisions, watchers=r.watchers,
            methods=[MethodStats(method=m.method, calls=m.calls, errors=m.errors)
                     for m in r.methods],
            start_time_ns=_wire.timestamp_ns(r.start_time), incarnation=r.incarnation)

    def health(self, service: str = "", *, timeout: Optional[float] = None) -> str:
        """grpc.health.v1 Check of `service` (``""``: the server as a whole): the serving
        status name, ``"SERVING"`` or ``"NOT_SERVING"`` (while shutting down). Not retried:
        it reports the state of this moment."""
        r = self._call(self._health, HealthCheckRequest(service=service), timeout, retry=False)
        return SERVING_STATUS_NAMES.get(r.status, "UNKNOWN")

    # ------------------------------------------------------------------------------ watches

    def watch_tree(self, root: str = "", *, start_after_revision: int = 0,
                   resync_with_snapshot: bool = False, timeout: Optional[float] = None,
                   max_reconnects: int = 0, initial_backoff: float = 0.1,
                   max_backoff: float = 2.0,
                   on_disconnect: Optional[Callable[[errors.FrametreeError], None]] = None
                   ) -> TreeWatch:
        """An iterator of :class:`~frametree.results.TreeEvent`: every committed revision
        after ``start_after_revision``, in order (0: a snapshot event of the tree first), of
        the whole forest or `root`'s subtree. It reconnects after UNAVAILABLE (a server
        restart, the network) with backoff and resumes after the last revision it delivered,
        with no gap and no duplicate, as the C++ client. ``timeout``: the most the whole watch
        may run (None: until closed). See :class:`frametree.watch.TreeWatch`."""
        return TreeWatch(self, root=root, start_after_revision=start_after_revision,
                         resync_with_snapshot=resync_with_snapshot, timeout=timeout,
                         max_reconnects=max_reconnects, initial_backoff=initial_backoff,
                         max_backoff=max_backoff, on_disconnect=on_disconnect)

    def watch_transform(self, target: str, source: str, time: Optional[str] = None, *,
                        interpolation: str = "sclerp", min_interval: Optional[DurationLike] = None,
                        deadband_angle_rad: float = 0.0, deadband_distance_m: float = 0.0,
                        timeout: Optional[float] = None, max_reconnects: int = 0,
                        initial_backoff: float = 0.1, max_backoff: float = 2.0,
                        on_disconnect: Optional[Callable[[errors.FrametreeError], None]] = None
                        ) -> TransformWatch:
        """An iterator of :class:`~frametree.results.TransformEvent`: ``X_target_source`` now,
        then on every change of its path (``time``: None or ``"latest_common"``; a watch
        follows the newest revision). At most one event per ``min_interval``; a deadband
        drops changes smaller than the angle (rad) and distance (m). Reconnects as
        :meth:`watch_tree`; values at revisions already delivered are dropped."""
        mode, ns = _wire.time_fields(time, "time")
        if ns is not None:
            raise ValueError("watch_transform: time must be None or 'latest_common' "
                             "(a watch follows the newest revision)")
        lookup = pb.LookupRequest(target_frame=target, source_frame=source, mode=mode,
                                  interpolation=_wire.interpolation(interpolation))
        request = pb.WatchTransformRequest(lookup=lookup, deadband_angle_rad=deadband_angle_rad,
                                           deadband_distance_m=deadband_distance_m)
        if min_interval is not None:
            request.min_interval.CopyFrom(_wire.duration(duration_ns(min_interval,
                                                                     "min_interval")))
        return TransformWatch(self, request, timeout=timeout, max_reconnects=max_reconnects,
                              initial_backoff=initial_backoff, max_backoff=max_backoff,
                              on_disconnect=on_disconnect)

