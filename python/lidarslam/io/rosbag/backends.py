"""Opening a bag: which kind of file it is, and the two readers behind one interface.

:func:`_open` sniffs the path (a ROS1 ``.bag`` file, a ROS2 bag folder or
``metadata.yaml``, a ``.db3`` or ``.mcap`` file) and opens it with ``rosbags``
(:class:`_RosbagsBackend`), or, for a ROS1 bag that rosbags cannot open, with the
record walker of :mod:`lidarslam.io._ros1` (:class:`_WalkerBackend`). Both offer
the same few things: the topics with their types and message counts
(:class:`Topic`), a topic's md5sum, the raw messages of some topics in bag order,
a topic's first and last raw message, and deserialization with the bag's own
message definitions. Failures become :class:`~lidarslam.errors.InputError` naming
the file (:func:`_data_error`).
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NamedTuple

from lidarslam.errors import InputError
from lidarslam.io._files import PathLike
from lidarslam.io._ros1 import MAGIC, BagFormatError, Ros1Walker

_SQLITE_MAGIC = b"SQLite format 3\0"
_MCAP_MAGIC = b"\x89MCAP0\r\n"


class Topic(NamedTuple):
    msgtype: str | None  # None when the topic's connections disagree on the type
    count: int


def _describe(e: BaseException) -> str:
    """One line: the exception type and its message, whitespace collapsed, capped."""
    text = " ".join(str(e).split())
    if len(text) > 300:
        text = text[:297] + "..."
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def _data_error(path: PathLike, e: BaseException) -> InputError:
    if isinstance(e, BagFormatError):
        return InputError(f"corrupt bag: {e}", path)
    return InputError(f"corrupt or unreadable bag ({_describe(e)})", path)


def _sniff(path: Path) -> tuple[str, Path]:
    """``("ros1" | "ros2", path to open)``; InputError if ``path`` is no bag."""
    if not path.exists():
        raise InputError("no such file or folder", path)
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise InputError("is a folder but not a ROS2 bag (it has no metadata.yaml)", path)
        return "ros2", path
    if path.name == "metadata.yaml":
        return "ros2", path.parent
    try:
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError as e:
        raise InputError(f"cannot open: {e.strerror or e}", path) from e
    if head.startswith(MAGIC):
        return "ros1", path
    if head.startswith(b"#ROSBAG V"):
        version = head[len(b"#ROSBAG V") :].split(b"\n")[0].decode("ascii", errors="replace")
        raise InputError(f"ROS1 bag format {version} is not supported (only 2.0)", path)
    for magic, suffix in ((_SQLITE_MAGIC, ".db3"), (_MCAP_MAGIC, ".mcap")):
        if head.startswith(magic):
            if path.suffix != suffix:
                raise InputError(
                    f"looks like a ROS2 {suffix} file; its name must end in {suffix}", path
                )
            return "ros2", path
    if not head:
        raise InputError("empty file, not a ROS bag", path)
    raise InputError(
        "not a ROS bag (expected a ROS1 .bag file, a ROS2 bag folder or a .db3/.mcap file)", path
    )


def _require_rosbags(path: Path) -> None:
    try:
        import rosbags  # noqa: F401
    except ImportError:
        raise InputError(
            "reading ROS bags needs the `rosbags` package: pip install 'lidarslam[bags]'", path
        ) from None


def _open(path: Path, *, walker: bool = False) -> _RosbagsBackend | _WalkerBackend:
    """Open a bag with rosbags, or a ROS1 bag that rosbags refuses with the walker."""
    kind, target = _sniff(path)
    _require_rosbags(path)
    rosbags_error: Exception | None = None
    if not walker and (kind == "ros2" or target.suffix == ".bag"):
        try:
            return _RosbagsBackend(target, ros2=kind == "ros2")
        except Exception as e:  # rosbags raises many kinds, including AssertionError
            if kind == "ros2":
                raise _data_error(path, e) from e
            rosbags_error = e
    try:
        return _WalkerBackend(target)
    except Exception as e:
        err = _data_error(path, e)
        if rosbags_error is not None:
            err = InputError(f"{err.reason}; rosbags: {_describe(rosbags_error)}", path)
        raise err from e


class _RosbagsBackend:
    """A bag opened with ``rosbags.highlevel.AnyReader``."""

    name = "rosbags"

    def __init__(self, path: Path, *, ros2: bool):
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        self.ros2 = ros2
        # A ROS2 bag may carry no message definitions; then standard types apply.
        default = get_typestore(Stores.LATEST) if ros2 else None
        self._reader = AnyReader([path], default_typestore=default)
        self._reader.open()
        self._conns: dict[str, list[Any]] = defaultdict(list)
        for c in self._reader.connections:
            self._conns[c.topic].append(c)
        self.topics = {
            name: Topic(info.msgtype, int(info.msgcount))
            for name, info in self._reader.topics.items()
        }

    def md5(self, topic: str) -> str | None:
        digests = {c.digest for c in self._conns[topic]}
        return digests.pop() if len(digests) == 1 and not self.ros2 else None

    def messages(self, topics: set[str], start: int | None = None) -> Iterator[tuple[str, Any]]:
        conns = [c for t in topics for c in self._conns.get(t, [])]
        if not conns:
            return
        for c, _t, raw in self._reader.messages(conns, start=start):
            yield c.topic, raw

    def deserialize(self, topic: str, raw: Any) -> Any:
        return self._reader.deserialize(raw, self.topics[topic].msgtype)

    def first(self, topic: str) -> Any | None:
        gen = self.messages({topic})
        try:
            item = next(gen, None)
        finally:
            gen.close()
        return None if item is None else item[1]

    def last(self, topic: str) -> Any | None:
        """The last message, from a window at the end of the bag that grows until it has one."""
        begin, end = self._reader.start_time, self._reader.end_time
        window = 1_000_000_000
        while True:
            start = max(begin, end - window)
            last = None
            for _t, raw in self.messages({topic}, start=start):
                last = raw
            if last is not None or start <= begin:
                return last
            window *= 16

    def close(self) -> None:
        self._reader.close()


class _WalkerBackend:
    """A ROS1 bag read record by record (:class:`lidarslam.io._ros1.Ros1Walker`).

    Opening walks the whole file once to count the messages per topic (the walker
    does not trust the index).
    """

    name = "ros1-walker"
    ros2 = False

    def __init__(self, path: Path):
        self._walker = Ros1Walker(path)
        counts: Counter[str] = Counter()
        self._first: dict[str, bytes] = {}
        last: dict[str, Any] = {}
        for c, _t, raw in self._walker.messages():
            counts[c.topic] += 1
            if c.topic not in self._first:
                self._first[c.topic] = bytes(raw)
            last[c.topic] = raw
        self._last = {k: bytes(v) for k, v in last.items()}
        self._conns: dict[str, list[Any]] = defaultdict(list)
        for c in self._walker.connections.values():
            self._conns[c.topic].append(c)
        self.topics = {}
        for name, conns in sorted(self._conns.items()):
            types = {c.msgtype for c in conns}
            self.topics[name] = Topic(types.pop() if len(types) == 1 else None, counts[name])
        self._typestore: Any = None
        self._registered: set[str] = set()

    def md5(self, topic: str) -> str | None:
        digests = {c.md5sum for c in self._conns[topic]}
        return digests.pop() if len(digests) == 1 else None

    def messages(self, topics: set[str]) -> Iterator[tuple[str, Any]]:
        for c, _t, raw in self._walker.messages():
            if c.topic in topics:
                yield c.topic, raw

    def deserialize(self, topic: str, raw: Any) -> Any:
        """Deserialize with a type store built from the bag's own definitions."""
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        if self._typestore is None:
            self._typestore = get_typestore(Stores.EMPTY)
        conn = self._conns[topic][0]
        if conn.msgtype not in self._registered:
            self._typestore.register(get_types_from_msg(conn.msgdef, conn.msgtype))
            self._registered.add(conn.msgtype)
        return self._typestore.deserialize_ros1(raw, conn.msgtype)

    def first(self, topic: str) -> bytes | None:
        return self._first.get(topic)

    def last(self, topic: str) -> bytes | None:
        return self._last.get(topic)

    def close(self) -> None:
        pass


_Backend = _RosbagsBackend | _WalkerBackend
