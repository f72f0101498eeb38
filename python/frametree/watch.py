"""Watch iterators: :class:`TreeWatch` (WatchTree) and :class:`TransformWatch`
(WatchTransform), made by :meth:`Client.watch_tree` and :meth:`Client.watch_transform`.

A watch is an iterator that reads its stream in the caller's thread::

    with client.watch_tree() as watch:
        for event in watch:          # a TreeEvent per committed revision
            ...
            if done:
                break                # or watch.close() from another thread

It reconnects as the C++ client does (client/watch.cc): when the stream breaks with UNAVAILABLE
(the server restarts, the network fails) or with a CANCELLED the caller did not ask for (a
stopping server cancels its streams), it waits with backoff (``initial_backoff`` seconds
doubling to ``max_backoff``, ±20 %) and opens a new stream that resumes after the last revision
delivered: no revision is missed and none is delivered twice. ``max_reconnects`` bounds
consecutive failed reconnects (0: no bound; a delivered event resets the count). Any other
error ends the iteration by raising its :mod:`frametree.errors` exception (e.g. ``OutOfRange``
when the server no longer retains the revision to resume from; with
``resync_with_snapshot=True`` a tree watch then starts afresh with a snapshot event instead).
``timeout`` bounds the whole watch, reconnects included (``DeadlineExceeded``). After
:meth:`close` (from any thread) the iteration stops.
"""

from __future__ import annotations

import collections
import random
import threading
import time as _time
from typing import TYPE_CHECKING, Any, Callable, Deque, Iterator, Optional, TypeVar

import grpc

from . import _wire, errors
from ._proto import pb
from .results import TransformEvent, TreeChange, TreeEvent

if TYPE_CHECKING:  # pragma: no cover
    from .client import Client

__all__ = ["TreeWatch", "TransformWatch"]

# The initial metadata by which a server says it sends a snapshot in parts.
SNAPSHOT_PARTS_METADATA = "frametree-snapshot-parts"
_RECONNECT = (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.CANCELLED)
_JITTER = 0.2

E = TypeVar("E")


class _Broken(Exception):
    """A stream attempt that ended in a way that calls for a reconnect."""

    def __init__(self, error: errors.FrametreeError, at_once: bool = False) -> None:
        super().__init__(str(error))
        self.error = error
        self.at_once = at_once


class _Watch(Iterator[E]):
    """The reconnect loop shared by both watches; subclasses open the stream (_open) and turn
    its messages into events (_handle)."""

    def __init__(self, client: "Client", *, timeout: Optional[float], max_reconnects: int,
                 initial_backoff: float, max_backoff: float,
                 on_disconnect: Optional[Callable[[errors.FrametreeError], None]]) -> None:
        self._client = client
        self._deadline = None if timeout is None else _time.monotonic() + timeout
        self._max_reconnects = max_reconnects
        self._initial_backoff = initial_backoff
        self._max_backoff = max_backoff
        self._backoff = initial_backoff
        self._on_disconnect = on_disconnect
        self._failures = 0
        self._closed = threading.Event()
        self._lock = threading.Lock()
        # The stream of the current attempt (a grpc Call and iterator), or a backoff's probe.
        self._call: Any = None
        self._ready: Deque[E] = collections.deque()
        self._done = False
        #: Reconnections made so far.
        self.reconnects = 0
        #: The revision of the last event delivered (the start revision before any).
        self.last_revision = 0

    # --- the subclass's part

    def _request(self) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def _method(self) -> Callable[..., Any]:  # pragma: no cover - abstract
        raise NotImplementedError

    def _handle(self, message: Any) -> None:  # pragma: no cover - abstract
        """Turns one message into events appended to self._ready (possibly none)."""
        raise NotImplementedError

    def _stream_reset(self) -> None:
        """Forgets what one stream attempt gathered (a partial snapshot)."""

    def _on_error(self, error: errors.FrametreeError) -> Optional[_Broken]:
        """A chance to turn an error that ends the watch into a reconnect."""
        return None

    # --- the loop

    def close(self) -> None:
        """Ends the watch (from any thread): the iteration stops."""
        self._closed.set()
        with self._lock:
            call = self._call
        if call is not None:
            call.cancel()

    cancel = close

    def __enter__(self) -> "_Watch[E]":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown
            pass

    def __iter__(self) -> "_Watch[E]":
        return self

    def _open(self) -> Any:
        timeout = None
        if self._deadline is not None:
            timeout = max(self._deadline - _time.monotonic(), 0.0)
        call = self._method()(self._request(), timeout=timeout,
                              metadata=self._client._metadata)
        with self._lock:
            self._call = call
        if self._closed.is_set():
            call.cancel()
        return call

    def _deliver(self) -> E:
        self._failures = 0
        self._backoff = self._initial_backoff
        return self._ready.popleft()

    def __next__(self) -> E:
        while True:
            if self._ready:
                return self._deliver()
            if self._done or self._closed.is_set():
                self._finish()
                raise StopIteration
            try:
                call = self._call if self._call is not None else self._open()
                try:
                    message = next(call)
                except StopIteration:
                    # The server never ends a watch with OK: treat it as a break.
                    raise _Broken(errors.Unavailable("the server ended the watch stream")) \
                        from None
                except grpc.RpcError as e:
                    if self._closed.is_set():
                        continue
                    error = errors.from_rpc_error(e)
                    if e.code() in _RECONNECT:
                        raise _Broken(error) from None
                    broken = self._on_error(error)
                    if broken is None:
                        self._finish()
                        raise error from None
                    raise broken from None
                try:
                    self._handle(message)
                except errors.FrametreeError:
                    self._finish()  # an answer that does not read: the watch cannot go on
                    raise
            except _Broken as broken:
                self._reconnect(broken)

    def _finish(self) -> None:
        self._done = True
        with self._lock:
            call, self._call = self._call, None
        if call is not None:
            call.cancel()

    def _reconnect(self, broken: _Broken) -> None:
        with self._lock:
            call, self._call = self._call, None
        if call is not None:
            call.cancel()
        self._stream_reset()
        if self._closed.is_set():
            return
        if self._client._closed:
            self._finish()
            raise errors.Cancelled("the watch's client was closed") from None
        now = _time.monotonic()
        if self._deadline is not None and now >= self._deadline:
            self._finish()
            raise errors.DeadlineExceeded(
                f"watch deadline exceeded (last error: {broken.error.message})") from None
        self.reconnects += 1
        if broken.at_once:
            return
        self._failures += 1
        if self._max_reconnects > 0 and self._failures >= self._max_reconnects:
            self._finish()
            raise broken.error from None
        if self._on_disconnect is not None:
            self._on_disconnect(broken.error)
        wait = self._backoff * random.uniform(1.0 - _JITTER, 1.0 + _JITTER)
        if self._deadline is not None:
            wait = min(wait, max(self._deadline - now, 0.0))
        self._backoff = min(self._backoff * 2.0, self._max_backoff)
        if wait > 0:
            self._client._backoff_wait(wait, started=self._set_call, interrupt=self._closed)
            self._set_call(None)

    def _set_call(self, call: Any) -> None:
        with self._lock:
            self._call = call
        if call is not None and self._closed.is_set():
            call.cancel()


class TreeWatch(_Watch[TreeEvent]):
    """Committed revisions of the tree (or a subtree), as :class:`TreeEvent`, in order.

    Started at revision 0, the first event is a snapshot (``snapshot=True``: every frame as
    ``"created"``, parents first); a snapshot the server sends in parts is delivered as one
    event, and asked for again if the stream breaks before its last part.
    """

    def __init__(self, client: "Client", *, root: str, start_after_revision: int,
                 resync_with_snapshot: bool, **loop: Any) -> None:
        super().__init__(client, **loop)
        self.root = root
        self.last_revision = start_after_revision
        self._want_snapshot = start_after_revision == 0
        self._resync = resync_with_snapshot
        self._snapshot: Optional[TreeEvent] = None

    def _method(self) -> Callable[..., Any]:
        return self._client._stub.WatchTree

    def _request(self) -> Any:
        return pb.WatchTreeRequest(
            root=self.root, start_after_revision=0 if self._want_snapshot else self.last_revision)

    def _stream_reset(self) -> None:
        self._snapshot = None

    def _on_error(self, error: errors.FrametreeError) -> Optional[_Broken]:
        if isinstance(error, errors.OutOfRange) and self._resync and not self._want_snapshot:
            self._want_snapshot = True  # history lost: start again from a snapshot
            return _Broken(error, at_once=True)
        return None

    def _push(self, event: TreeEvent) -> None:
        self._want_snapshot = False
        self.last_revision = event.revision
        self._ready.append(event)

    def _handle(self, message: Any) -> None:
        # Drop anything already delivered (a server resending after a resume).
        if not (message.snapshot and self._want_snapshot) and \
                message.revision <= self.last_revision:
            return
        event = _tree_event(message)
        if message.snapshot:
            if self._snapshot is not None:
                if event.revision != self._snapshot.revision:
                    raise errors.Internal(
                        f"WatchTree: a snapshot part of revision {event.revision} followed "
                        f"parts of revision {self._snapshot.revision}")
                self._snapshot.changes.extend(event.changes)
            else:
                self._snapshot = event
            # A server without snapshot parts says so by the missing initial metadata and
            # sends its snapshot as one event.
            if not message.snapshot_complete and self._in_parts():
                return
            snapshot, self._snapshot = self._snapshot, None
            self._push(snapshot)
            return
        if self._snapshot is not None:
            snapshot, self._snapshot = self._snapshot, None
            self._push(snapshot)
        self._push(event)

    def _in_parts(self) -> bool:
        try:
            metadata = self._call.initial_metadata() or ()
        except Exception:
            return False
        return any(key == SNAPSHOT_PARTS_METADATA for key, _ in metadata)


class TransformWatch(_Watch[TransformEvent]):
    """``X_target_source`` as :class:`TransformEvent`: the current value, then one per
    revision that changed its path (coalesced by the request's interval and deadband); a
    failing lookup is an event with ``error`` and the watch goes on."""

    def __init__(self, client: "Client", request: Any, **loop: Any) -> None:
        super().__init__(client, **loop)
        self._request_message = request
        self._delivered_any = False

    def _method(self) -> Callable[..., Any]:
        return self._client._stub.WatchTransform

    def _request(self) -> Any:
        return self._request_message

    def _handle(self, message: Any) -> None:
        if message.HasField("value"):
            event = TransformEvent(revision=message.value.revision,
                                   value=_wire.lookup_result(message.value, None))
        else:
            event = TransformEvent(revision=message.error.revision,
                                   error=errors.from_detail(message.error))
        # After a reconnect the server first sends the current value: already delivered when
        # no revision came in between.
        if self._delivered_any and event.revision <= self.last_revision:
            return
        self._delivered_any = True
        self.last_revision = event.revision
        self._ready.append(event)


def _tree_event(message: Any) -> TreeEvent:
    changes = [TreeChange(kind=_wire.CHANGE_KINDS.get(c.kind, "unspecified"),
                          frame=_wire.frame_from_proto(c.frame),
                          samples=[_wire.sample_from_proto(s) for s in c.samples])
               for c in message.changes]
    return TreeEvent(revision=message.revision,
                     commit_time_ns=_wire.timestamp_ns(message.commit_time),
                     authority=message.authority, snapshot=message.snapshot, changes=changes)
