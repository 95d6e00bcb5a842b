"""
Reading and writing rosbag2 bags (sqlite3 and mcap) with ``rosbags``, no rclpy.

:class:`BagReader` opens a bag directory (or a bare ``.mcap`` / ``.db3``
file) and turns every problem (missing path, empty directory, broken
``metadata.yaml``, truncated storage file, ...) into a one-line
:class:`BagError` naming the bag. :class:`BagWriter` writes raw CDR.
:func:`iter_image_frames` yields the images of one topic
(``sensor_msgs/Image`` or ``CompressedImage``) as
:class:`vspeed_ros.core.intake.frame.Frame` with ``stamp`` = ``header.stamp``: the
offline ``estimate`` tool reads bags through it. Messages built here
(:func:`image_cdr`, :func:`camera_info_cdr`) are serialised by rosbags'
typestore and are byte-compatible with rclpy's.
"""

from collections.abc import Iterator
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
import sqlite3
import struct
from typing import Any, Self

import apsw
import numpy as np
from rosbags.interfaces import Connection, MessageDefinitionFormat
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer, WriterError
from rosbags.serde import SerdeError
from rosbags.typesys import get_types_from_msg, get_typestore, Stores, TypesysError

from vspeed_ros.core.intake.frame import Frame
from vspeed_ros.ros.codec import compressed_to_numpy, DEFAULT_MAX_PIXELS, image_to_numpy, \
    ImageDecodeError

#: Message types :func:`iter_image_frames` reads.
IMAGE_TYPES = ('sensor_msgs/msg/Image', 'sensor_msgs/msg/CompressedImage')
#: Storage names accepted by :class:`BagWriter`.
STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
# What a damaged storage file or message can raise inside rosbags.
_READ_ERRORS = (ReaderError, apsw.Error, sqlite3.Error, OSError, struct.error, EOFError,
                IndexError, KeyError, ValueError, UnicodeDecodeError, AssertionError)
_DESERIALIZE_ERRORS = (SerdeError, struct.error, IndexError, ValueError, UnicodeDecodeError,
                       AssertionError, KeyError, TypeError, OverflowError, MemoryError)


def absolute(topic: str) -> str:
    """
    Return a topic name with a leading slash.

    Parameters
    ----------
    topic : str
        ``image_raw`` or ``/image_raw``.

    Returns
    -------
    str
        ``/image_raw``.

    """
    return '/' + topic.lstrip('/')


class BagError(ValueError):
    """A bag that cannot be read or written; the message is one line naming it."""


def _one_line(err: BaseException) -> str:
    """
    Return an exception's text on one line.

    Parameters
    ----------
    err : BaseException
        Any exception.

    Returns
    -------
    str
        Its message with newlines replaced, or its type name when empty.

    """
    text = ' '.join(str(err).split())
    return text or type(err).__name__


@lru_cache(maxsize=1)
def _jazzy_typestore() -> Any:
    """
    Return the shared rosbags typestore of ROS 2 Jazzy message types.

    Returns
    -------
    rosbags.typesys.store.Typestore
        Cached; types found in bags are registered into it.

    """
    return get_typestore(Stores.ROS2_JAZZY)


def typestore() -> Any:
    """
    Return the rosbags typestore used for (de)serialisation.

    Returns
    -------
    rosbags.typesys.store.Typestore
        The ROS 2 Jazzy types plus any registered from bags.

    """
    return _jazzy_typestore()


@dataclass(frozen=True)
class TopicSummary:
    """
    One topic of a bag.

    Attributes
    ----------
    name : str
        Topic name as recorded (absolute, e.g. ``/image_raw``).
    msgtype : str
        ``pkg/msg/Type``.
    count : int
        Number of messages.

    """

    name: str
    msgtype: str
    count: int


class _ClosedOnExit:
    """A bag used as a context manager: leaving ``with`` calls the subclass's ``close()``."""

    def __enter__(self) -> Self:
        """
        Enter the context.

        Returns
        -------
        object
            This reader or writer.

        """
        return self

    def __exit__(self, *exc: object) -> None:
        """
        Close the bag whatever happened (a writer writes its metadata).

        Parameters
        ----------
        *exc : object
            Exception information (ignored).

        """
        self.close()


class BagReader(_ClosedOnExit):
    """
    Open a rosbag2 for reading; use as a context manager.

    Parameters
    ----------
    path : str or pathlib.Path
        Bag directory (with ``metadata.yaml``) or a ``.mcap`` / ``.db3`` file.

    Raises
    ------
    BagError
        Missing path, empty directory, no or broken ``metadata.yaml``,
        unreadable or truncated storage file, unsupported format.

    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f'bag {self.path}: does not exist')
        if self.path.is_dir():
            if not any(self.path.iterdir()):
                raise BagError(f'bag {self.path}: empty directory (no metadata.yaml, no data)')
            if not (self.path / 'metadata.yaml').is_file():
                raise BagError(f'bag {self.path}: no metadata.yaml (not a rosbag2 directory)')
        try:
            self._reader = Reader(self.path)
            self._reader.open()
        except FileNotFoundError as err:
            raise BagError(f'bag {self.path}: {_one_line(err)}') from err
        except _READ_ERRORS as err:
            what = 'broken metadata.yaml' if 'metadata' in str(err).lower() or 'yaml' in \
                str(err).lower() else 'damaged or truncated storage file'
            raise BagError(f'bag {self.path}: {what}: {_one_line(err)}') from err
        self._register_bag_types()

    def _register_bag_types(self) -> None:
        """Register message definitions stored in the bag that the typestore lacks."""
        store = typestore()
        for connection in self._reader.connections:
            if connection.msgtype in store.fielddefs:
                continue
            if connection.msgdef.format == MessageDefinitionFormat.MSG and connection.msgdef.data:
                try:
                    store.register(get_types_from_msg(connection.msgdef.data,
                                                      connection.msgtype))
                except (TypesysError, ValueError):
                    continue  # stays unknown: deserialize() reports it

    def close(self) -> None:
        """Close the bag (safe to call twice)."""
        if self._reader.is_open:
            self._reader.close()

    @property
    def topics(self) -> dict[str, TopicSummary]:
        """
        Return the topics of the bag.

        Returns
        -------
        dict
            Topic name -> :class:`TopicSummary`.

        """
        summary: dict[str, TopicSummary] = {}
        for connection in self._reader.connections:
            old = summary.get(connection.topic)
            count = connection.msgcount + (old.count if old else 0)
            summary[connection.topic] = TopicSummary(connection.topic, connection.msgtype, count)
        return summary

    @property
    def start_time_ns(self) -> int:
        """
        Return the receive time of the first message.

        Returns
        -------
        int
            Nanoseconds (0 for an empty bag).

        """
        return self._reader.start_time if self._reader.message_count else 0

    @property
    def message_count(self) -> int:
        """
        Return the number of messages in the bag.

        Returns
        -------
        int
            All topics together.

        """
        return self._reader.message_count

    def resolve_topic(self, topic: str) -> str:
        """
        Find a topic of the bag given with or without its leading slash.

        Parameters
        ----------
        topic : str
            ``image_raw`` or ``/image_raw``.

        Returns
        -------
        str
            The name as recorded.

        Raises
        ------
        BagError
            No such topic.

        """
        names = self.topics
        for candidate in (topic, absolute(topic)):
            if candidate in names:
                return candidate
        raise BagError(f'bag {self.path}: no topic {topic!r} (topics: '
                       f'{", ".join(sorted(names)) or "none"})')

    def messages(self, topics: list[str] | None = None,
                 start_ns: int | None = None) -> Iterator[tuple[str, str, int, bytes]]:
        """
        Yield raw messages in receive-time order.

        Parameters
        ----------
        topics : list of str, optional
            Topics to read (default all).
        start_ns : int, optional
            Skip messages received before this time (ns).

        Returns
        -------
        Iterator[tuple]
            ``(topic, msgtype, receive time ns, CDR bytes)``.

        Raises
        ------
        BagError
            A storage file that breaks off or is damaged mid-way (the
            messages before it have been yielded).

        """
        wanted = None if topics is None else {self.resolve_topic(t) for t in topics}
        connections: list[Connection] = [c for c in self._reader.connections
                                         if wanted is None or c.topic in wanted]
        if not connections:
            return
        try:
            for connection, timestamp, raw in self._reader.messages(connections, start=start_ns):
                yield connection.topic, connection.msgtype, int(timestamp), bytes(raw)
        except _READ_ERRORS as err:
            raise BagError(f'bag {self.path}: damaged or truncated storage: '
                           f'{_one_line(err)}') from err

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        """
        Deserialise a CDR message with the typestore.

        Parameters
        ----------
        raw : bytes
            CDR data.
        msgtype : str
            ``pkg/msg/Type``.

        Returns
        -------
        object
            A rosbags message (attributes as in ROS; arrays as numpy).

        Raises
        ------
        BagError
            Unknown type or data that does not decode as that type.

        """
        return deserialize(raw, msgtype, where=f'bag {self.path}')


def deserialize(raw: bytes, msgtype: str, *, where: str = 'message') -> Any:
    """
    Deserialise CDR bytes of a known type (rosbags, no rclpy).

    Parameters
    ----------
    raw : bytes
        CDR data.
    msgtype : str
        ``pkg/msg/Type``.
    where : str, optional
        Prefix of the error message (the bag).

    Returns
    -------
    object
        The rosbags message.

    Raises
    ------
    BagError
        Unknown type, or data that does not decode.

    """
    store = typestore()
    if msgtype not in store.fielddefs:
        raise BagError(f'{where}: unknown message type {msgtype}')
    try:
        return store.deserialize_cdr(raw, msgtype)
    except _DESERIALIZE_ERRORS as err:
        raise BagError(f'{where}: corrupt {msgtype} message: {_one_line(err)}') from err


class BagWriter(_ClosedOnExit):
    """
    Write raw CDR messages into a new rosbag2; use as a context manager.

    Parameters
    ----------
    path : str or pathlib.Path
        Bag directory to create (must not exist).
    storage : str, optional
        ``'mcap'`` (default) or ``'sqlite3'``.

    Raises
    ------
    BagError
        Unknown storage, existing path, or a directory that cannot be made.

    """

    def __init__(self, path: str | Path, storage: str = 'mcap') -> None:
        self.path = Path(path)
        if storage not in STORAGES:
            raise BagError(f'bag {self.path}: unknown storage {storage!r} (mcap or sqlite3)')
        self.storage = storage
        try:
            self._writer = Writer(self.path, version=Writer.VERSION_LATEST,
                                  storage_plugin=STORAGES[storage])
            self._writer.open()
        except (WriterError, OSError) as err:
            raise BagError(f'bag {self.path}: cannot create: {_one_line(err)}') from err
        self._connections: dict[str, Connection] = {}
        self.counts: dict[str, int] = {}
        self._open = True

    def add_topic(self, topic: str, msgtype: str) -> None:
        """
        Declare a topic before writing to it.

        Parameters
        ----------
        topic : str
            Absolute topic name.
        msgtype : str
            ``pkg/msg/Type``; must be known to the typestore.

        Raises
        ------
        BagError
            Unknown type, or a topic declared twice with another type.

        """
        if topic in self._connections:
            if self._connections[topic].msgtype != msgtype:
                raise BagError(f'bag {self.path}: topic {topic} already has type '
                               f'{self._connections[topic].msgtype}, not {msgtype}')
            return
        if msgtype not in typestore().fielddefs:
            raise BagError(f'bag {self.path}: unknown message type {msgtype} for {topic}')
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=typestore())
        self.counts[topic] = 0

    def write(self, topic: str, timestamp_ns: int, raw: bytes) -> None:
        """
        Append one message.

        Parameters
        ----------
        topic : str
            A topic declared with :meth:`add_topic`.
        timestamp_ns : int
            Receive (log) time in nanoseconds.
        raw : bytes
            CDR data.

        Raises
        ------
        BagError
            Undeclared topic or a closed bag.

        """
        if not self._open:
            raise BagError(f'bag {self.path}: already closed')
        if topic not in self._connections:
            raise BagError(f'bag {self.path}: topic {topic} was not added')
        self._writer.write(self._connections[topic], int(timestamp_ns), raw)
        self.counts[topic] += 1

    def close(self) -> None:
        """Finish the storage file and write ``metadata.yaml`` (safe to call twice)."""
        if self._open:
            self._open = False
            self._writer.close()


def _header(stamp_ns: int, frame_id: str) -> Any:
    """
    Build a rosbags ``std_msgs/Header``.

    Parameters
    ----------
    stamp_ns : int
        Stamp in nanoseconds.
    frame_id : str
        Frame id.

    Returns
    -------
    object
        The header.

    """
    types = typestore().types
    stamp = types['builtin_interfaces/msg/Time'](sec=int(stamp_ns // 1_000_000_000),
                                                 nanosec=int(stamp_ns % 1_000_000_000))
    return types['std_msgs/msg/Header'](stamp=stamp, frame_id=frame_id)


def image_cdr(image: np.ndarray, encoding: str, stamp_ns: int, frame_id: str) -> bytes:
    """
    Serialise an array as a ``sensor_msgs/Image`` (CDR, little-endian).

    Parameters
    ----------
    image : numpy.ndarray
        ``(H, W)`` mono8 or ``(H, W, 3)`` bgr8 uint8 image.
    encoding : str
        ``'mono8'`` or ``'bgr8'``.
    stamp_ns : int
        ``header.stamp`` in nanoseconds.
    frame_id : str
        ``header.frame_id``.

    Returns
    -------
    bytes
        CDR of the message.

    Raises
    ------
    ValueError
        An image that does not fit the encoding.

    """
    channels = {'mono8': 1, 'bgr8': 3}.get(encoding)
    if channels is None or image.dtype != np.uint8 or image.ndim != (2 if channels == 1 else 3):
        raise ValueError(f'image of dtype {image.dtype} and shape {image.shape} cannot be '
                         f'written as {encoding} (mono8 or bgr8 uint8)')
    data = np.ascontiguousarray(image).reshape(-1)
    msg = typestore().types['sensor_msgs/msg/Image'](
        header=_header(stamp_ns, frame_id), height=image.shape[0], width=image.shape[1],
        encoding=encoding, is_bigendian=0, step=image.shape[1] * channels, data=data)
    return bytes(typestore().serialize_cdr(msg, 'sensor_msgs/msg/Image'))


def camera_info_cdr(fields: dict, stamp_ns: int, frame_id: str) -> bytes:
    """
    Serialise a ``sensor_msgs/CameraInfo`` from :func:`codec.camera_info_fields`.

    Parameters
    ----------
    fields : dict
        ``width``, ``height``, ``distortion_model``, ``d``, ``k``, ``r``, ``p``.
    stamp_ns : int
        ``header.stamp`` in nanoseconds.
    frame_id : str
        ``header.frame_id``.

    Returns
    -------
    bytes
        CDR of the message.

    """
    types = typestore().types
    roi = types['sensor_msgs/msg/RegionOfInterest'](x_offset=0, y_offset=0, height=0, width=0,
                                                    do_rectify=False)
    msg = types['sensor_msgs/msg/CameraInfo'](
        header=_header(stamp_ns, frame_id), height=fields['height'], width=fields['width'],
        distortion_model=fields['distortion_model'],
        d=np.asarray(fields['d'], dtype=np.float64), k=np.asarray(fields['k'], dtype=np.float64),
        r=np.asarray(fields['r'], dtype=np.float64), p=np.asarray(fields['p'], dtype=np.float64),
        binning_x=0, binning_y=0, roi=roi)
    return bytes(typestore().serialize_cdr(msg, 'sensor_msgs/msg/CameraInfo'))


def image_topics(bag: BagReader) -> list[str]:
    """
    List the topics of a bag that carry images.

    Parameters
    ----------
    bag : BagReader
        An open bag.

    Returns
    -------
    list of str
        Topics of type ``sensor_msgs/msg/Image`` or ``CompressedImage``.

    """
    return sorted(name for name, info in bag.topics.items() if info.msgtype in IMAGE_TYPES)


class ImageBagFrames:
    """
    The images of one bag topic as Frames; iterate once.

    Parameters
    ----------
    path : str or pathlib.Path
        The bag.
    topic : str, optional
        Image topic; by default the only image topic, or the one whose name
        ends in ``image_raw`` when there are several.
    max_pixels : int, optional
        Larger images are dropped and counted.

    Attributes
    ----------
    topic, msgtype : str
        The topic read and its type.
    count : int
        Messages on the topic.
    dropped : int
        Messages that could not be decoded (counted, skipped).
    last_error : str
        Why the last one was dropped.

    Raises
    ------
    BagError
        Unreadable bag, no (unique) image topic, a topic that is not an
        image type, or a topic with no messages.

    """

    def __init__(self, path: str | Path, topic: str | None = None, *,
                 max_pixels: int = DEFAULT_MAX_PIXELS) -> None:
        self.bag = BagReader(path)
        try:
            self.topic = self._choose_topic(topic)
            info = self.bag.topics[self.topic]
            if info.msgtype not in IMAGE_TYPES:
                raise BagError(f'bag {self.bag.path}: topic {self.topic} has type '
                               f'{info.msgtype}, not an image type ({", ".join(IMAGE_TYPES)})')
            if info.count == 0:
                raise BagError(f'bag {self.bag.path}: topic {self.topic} has no messages')
        except BagError:
            self.bag.close()
            raise
        self.msgtype = info.msgtype
        self.count = info.count
        self.max_pixels = max_pixels
        self.dropped = 0
        self.last_error = ''

    def _choose_topic(self, topic: str | None) -> str:
        """
        Pick the image topic to read.

        Parameters
        ----------
        topic : str or None
            As given by the caller.

        Returns
        -------
        str
            The topic name as recorded.

        Raises
        ------
        BagError
            None or several candidate topics.

        """
        if topic:
            return self.bag.resolve_topic(topic)
        candidates = image_topics(self.bag)
        raw = [t for t in candidates if t.endswith('image_raw')]
        if len(candidates) == 1:
            return candidates[0]
        if len(raw) == 1:
            return raw[0]
        if not candidates:
            raise BagError(f'bag {self.bag.path}: has no sensor_msgs Image or CompressedImage '
                           f'topic')
        raise BagError(f'bag {self.bag.path}: several image topics ({", ".join(candidates)}); '
                       f'choose one')

    def __iter__(self) -> Iterator[Frame]:
        """
        Yield the decoded images with ``stamp = header.stamp`` in seconds.

        Returns
        -------
        Iterator[Frame]
            ``index`` counts the topic's messages from 0 (dropped ones too).

        Raises
        ------
        BagError
            A storage file that breaks off mid-way.

        """
        try:
            for index, (_, msgtype, _, raw) in enumerate(self.bag.messages([self.topic])):
                try:
                    msg = self.bag.deserialize(raw, msgtype)
                    if msgtype == 'sensor_msgs/msg/Image':
                        image = image_to_numpy(msg, max_pixels=self.max_pixels)
                    else:
                        image = compressed_to_numpy(msg, max_pixels=self.max_pixels)
                except (BagError, ImageDecodeError) as err:
                    self.dropped += 1
                    self.last_error = f'message {index}: {err}'
                    continue
                stamp = int(msg.header.stamp.sec) + int(msg.header.stamp.nanosec) * 1e-9
                yield Frame(image=image, stamp=stamp, index=index)
        finally:
            self.bag.close()


def iter_image_frames(path: str | Path, topic: str | None = None, *,
                      max_pixels: int = DEFAULT_MAX_PIXELS) -> ImageBagFrames:
    """
    Open the images of a bag topic as an iterable of Frames.

    Parameters
    ----------
    path : str or pathlib.Path
        The bag directory or storage file.
    topic : str, optional
        See :class:`ImageBagFrames`.
    max_pixels : int, optional
        Larger images are dropped and counted.

    Returns
    -------
    ImageBagFrames
        Iterable of :class:`vspeed_ros.core.intake.frame.Frame`, with ``dropped``.

    Raises
    ------
    BagError
        See :class:`ImageBagFrames`.

    """
    return ImageBagFrames(path, topic, max_pixels=max_pixels)
