"""A rosbag2-compatible MCAP bag writer (``<bag>/<bag>_N.mcap`` + ``metadata.yaml``).

Built on ``mcap.writer.Writer``; messages are the CDR bytes as they came from the wire
(``raw=True`` subscriptions) or from ``rclpy.serialization.serialize_message``. What makes
the files rosbag2's: profile ``ros2``; one schema per type, named ``pkg/msg/Type``,
encoding ``ros2msg``, the ``.msg`` text with its dependencies (:mod:`.schema`); channels
with message encoding ``cdr`` and metadata ``offered_qos_profiles`` (YAML) and
``topic_type_hash``; log time = receive time, publish time = send time; a metadata record
``rosbag2`` with ``serialized_metadata`` at the end of every file; ``metadata.yaml``
version 9 next to the files (:mod:`.metadata`).

Crash safety: chunks are small (``chunk_size``) and :meth:`BagWriter.flush`, called
periodically by the recorder, closes the open chunk and hands everything to the OS. A
process killed without :meth:`close` leaves files without summary whose data, up to the
last flush, every streaming MCAP reader reads; ``caster-bench recover`` turns them into
proper files. ``metadata.yaml`` is rewritten atomically at every :meth:`checkpoint`, so
the directory always has a complete (if not up to date) one, with
``custom_data['caster_bench.status']`` saying ``recording``, ``finished``, ``failed`` or
``recovered``.

Errors: an existing bag directory is never reused (:class:`BagExistsError`); a parent
that cannot be written or a failing write (full disk, quota, file size limit) raise
:class:`BagWriteError`. After a failed write the current file is cut back to the end of
its last complete flush, so what was recorded before stays readable. A bag directory
deleted or replaced while recording (checked at every flush) raises :class:`BagGoneError`:
what was written into it is gone. A ``metadata.yaml`` that cannot be rewritten (the
directory made read-only) stops nothing: the data still goes into the open file,
:attr:`BagWriter.metadata_error` says why the one on disk is stale, and every checkpoint
tries again.
"""

from __future__ import annotations

import errno
import os
import time
from typing import Any, Callable, Mapping

from mcap.writer import CompressionType, Writer

from . import metadata as md
from .schema import MessageDefinitions, SchemaError

_COMPRESSION = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE, '': CompressionType.NONE}

STATUS_KEY = 'caster_bench.status'


class BagError(Exception):
    """Base of the errors of the bag writer."""


class BagExistsError(BagError, FileExistsError):
    """The bag directory exists already (a bag is never overwritten)."""


class BagWriteError(BagError, OSError):
    """A write to the bag failed."""


class BagGoneError(BagWriteError):
    """The bag directory was deleted or replaced while recording."""


def _library() -> str:
    try:
        from importlib.metadata import version
        return f"caster_bench-{version('caster_bench')}; mcap-python"
    except Exception:  # noqa: BLE001 - not installed as a distribution (source tree)
        return 'caster_bench; mcap-python'


def file_name(bag_name: str, index: int) -> str:
    """Return the name of file ``index`` of bag ``bag_name``."""
    return f'{bag_name}_{index}.mcap'


class _Topic:
    __slots__ = ('name', 'type', 'qos', 'type_hash', 'schema_text', 'count', 'file_count',
                 'flushed_file_count', 'channel_id')

    def __init__(self, name, type_name, qos, type_hash, schema_text):
        self.name = name
        self.type = type_name
        self.qos = list(qos)
        self.type_hash = type_hash
        self.schema_text = schema_text
        self.count = 0               # in finished files
        self.file_count = 0          # in the current file
        self.flushed_file_count = 0  # in the current file, as of the last flush
        self.channel_id = -1


class BagWriter:
    """Writes one bag directory.

    ``bag_dir`` must not exist (its parent must). ``max_duration_ns`` / ``max_size`` > 0
    split into ``<bag>_1.mcap``, ... once the current file spans that much log time or
    holds that many bytes (checked at every :meth:`flush`). ``custom_data`` is a callable
    returning the ``custom_data`` strings to put into ``metadata.yaml``.
    """

    def __init__(self, bag_dir: str, *, chunk_size: int = 64 * 1024,
                 compression: str = 'zstd', max_duration_ns: int = 0, max_size: int = 0,
                 definitions: MessageDefinitions | None = None,
                 custom_data: Callable[[], Mapping[str, str]] | None = None):
        if compression not in _COMPRESSION:
            raise ValueError(f'compression={compression!r}: one of zstd, lz4, none')
        if chunk_size < 1024:
            raise ValueError(f'chunk_size={chunk_size} bytes must be >= 1024')
        if max_duration_ns < 0 or max_size < 0:
            raise ValueError('max_duration and max_size must be >= 0 (0: no split)')
        self.bag_dir = os.path.abspath(bag_dir)
        self.name = os.path.basename(self.bag_dir.rstrip(os.sep))
        self._chunk_size = int(chunk_size)
        self._compression = _COMPRESSION[compression]
        self._max_duration = int(max_duration_ns)
        self._max_size = int(max_size)
        self._defs = definitions or MessageDefinitions()
        self._custom_data = custom_data or (lambda: {})
        self.topics: list[_Topic] = []
        self._by_name: dict[str, int] = {}
        self._schema_ids: dict[str, int] = {}
        self._files: list[dict[str, Any]] = []   # finished files (metadata entries)
        self._mcap: Writer | None = None
        self._stream = None
        self._index = -1
        self._start = 0      # log time range of the current file
        self._end = 0
        self._n_file = 0
        self._flushed = (0, 0, 0)   # (offset, start, end) at the last flush
        self.status = 'recording'
        self.error: str | None = None
        self.metadata_error: str | None = None   # why metadata.yaml on disk is stale
        self._checkpoint_time = ''               # of the last metadata.yaml written
        self._create_directory()
        self._dir_id = _identity(self.bag_dir)
        self._open_file(0)
        if not self.checkpoint():
            raise BagWriteError(errno.EACCES, self.metadata_error)

    # -- setup ---------------------------------------------------------------------------
    def _create_directory(self) -> None:
        parent = os.path.dirname(self.bag_dir)
        if not os.path.isdir(parent):
            raise BagWriteError(errno.ENOENT,
                                f'output directory {parent!r} does not exist')
        try:
            os.mkdir(self.bag_dir)
        except FileExistsError:
            raise BagExistsError(
                errno.EEXIST, f'bag directory {self.bag_dir!r} already exists; it is never '
                'overwritten (choose another bag_name or output_dir)') from None
        except OSError as exc:
            raise BagWriteError(exc.errno, f'cannot create bag directory {self.bag_dir!r}: '
                                f'{exc.strerror}') from None

    def _open_file(self, index: int) -> None:
        path = os.path.join(self.bag_dir, file_name(self.name, index))
        try:
            self._stream = open(path, 'xb', buffering=256 * 1024)
            self._mcap = Writer(self._stream, chunk_size=self._chunk_size,
                                compression=self._compression, enable_data_crcs=True)
            self._mcap.start(profile='ros2', library=_library())
            self._schema_ids = {}
            for i, topic in enumerate(self.topics):
                self._register(i, topic)
            self._mcap.flush()
        except OSError as exc:
            raise self._open_failed(path, index, exc) from None
        self._index = index
        self._start = self._end = 0
        self._n_file = 0
        for t in self.topics:
            t.file_count = t.flushed_file_count = 0
        self._flushed = (self._stream.tell(), 0, 0)

    def _register(self, i: int, topic: _Topic) -> None:
        sid = self._schema_ids.get(topic.type)
        if sid is None:
            sid = self._mcap.register_schema(topic.type, 'ros2msg',
                                             topic.schema_text.encode('utf-8'))
            self._schema_ids[topic.type] = sid
        topic.channel_id = self._mcap.register_channel(
            topic.name, 'cdr', sid,
            {'offered_qos_profiles': md.qos_yaml(topic.qos), 'topic_type_hash': topic.type_hash})

    def add_topic(self, name: str, type_name: str, qos_profiles=(), type_hash: str = '',
                  schema_text: str | None = None) -> int:
        """Register a topic (schema + channel); returns the id to pass to :meth:`write`."""
        if name in self._by_name:
            raise ValueError(f'topic {name!r} is already in the bag')
        if schema_text is None:
            schema_text = self._defs.full_text(type_name)   # SchemaError if unknown
        topic = _Topic(name, type_name, qos_profiles, type_hash or self._defs.type_hash(type_name),
                       schema_text)
        i = len(self.topics)
        try:
            self._register(i, topic)
        except OSError as exc:
            raise self._failed(exc) from None
        self.topics.append(topic)
        self._by_name[name] = i
        return i

    def topic_id(self, name: str) -> int | None:
        """Return the id of topic ``name``, or None."""
        return self._by_name.get(name)

    def add_qos(self, topic_id: int, profiles) -> None:
        """More publishers' QoS for a topic (metadata.yaml; the channel keeps its own)."""
        t = self.topics[topic_id]
        for q in profiles:
            if q not in t.qos:
                t.qos.append(q)

    # -- hot path ------------------------------------------------------------------------
    def write(self, topic_id: int, log_time: int, data, publish_time: int,
              sequence: int = 0) -> None:
        """Append one message (CDR bytes) to the open chunk."""
        topic = self.topics[topic_id]
        try:
            self._mcap.add_message(topic.channel_id, log_time, data, publish_time, sequence)
        except OSError as exc:
            raise self._failed(exc) from None
        topic.file_count += 1
        if self._n_file == 0:
            self._start = self._end = log_time
        elif log_time > self._end:
            self._end = log_time
        elif log_time < self._start:
            self._start = log_time
        self._n_file += 1

    # -- periodic ------------------------------------------------------------------------
    def flush(self) -> bool:
        """Close the open chunk and hand the data to the OS; split if due. True if split.

        Raises BagGoneError when the bag directory is no longer there, BagWriteError when a
        write fails.
        """
        self._check_directory()
        try:
            self._mcap.flush()
        except OSError as exc:
            raise self._failed(exc) from None
        self._flushed = (self._stream.tell(), self._start, self._end)
        for t in self.topics:
            t.flushed_file_count = t.file_count
        due = ((self._max_duration and self._n_file
                and self._end - self._start >= self._max_duration)
               or (self._max_size and self._flushed[0] >= self._max_size))
        if due:
            self._finish_file()
            self._open_file(self._index + 1)
            self.checkpoint()
            return True
        return False

    @property
    def bytes_written(self) -> int:
        """Count the bytes written so far (flushed ones of the open file included)."""
        done = 0
        for f in self._files:
            try:
                done += os.path.getsize(os.path.join(self.bag_dir, f['path']))
            except OSError:
                pass   # the bag directory was deleted: those bytes are gone
        return done + (self._flushed[0] if self._stream else 0)

    @property
    def message_count(self) -> int:
        """Count the messages written."""
        return sum(t.count + t.file_count for t in self.topics)

    @property
    def current_file(self) -> str:
        """Return the path of the file being written."""
        return os.path.join(self.bag_dir, file_name(self.name, self._index))

    def document(self, flushed_only: bool = False) -> dict[str, Any]:
        """Return the metadata.yaml contents; with ``flushed_only`` as of the last flush."""
        files = list(self._files)
        if self._stream is not None:
            if flushed_only:
                _, start, end = self._flushed
                n = sum(t.flushed_file_count for t in self.topics)
            else:
                start, end, n = self._start, self._end, self._n_file
            files.append(md.file_entry(file_name(self.name, self._index), start, end, n))
        topics = [md.topic_entry(t.name, t.type, t.qos, t.type_hash,
                                 t.count + (t.flushed_file_count if flushed_only
                                            else t.file_count))
                  for t in self.topics]
        custom = dict(self._custom_data())
        custom[STATUS_KEY] = self.status
        if self.error:
            custom['caster_bench.error'] = self.error
        return md.bag_metadata(files, topics, custom)

    def checkpoint(self) -> bool:
        """Rewrite metadata.yaml (atomically) with what is flushed so far; False if it failed.

        A failure stops nothing (the data goes on into the open file): it is kept in
        :attr:`metadata_error` until a later checkpoint succeeds.
        """
        since = self._checkpoint_time
        try:
            md.write(self.bag_dir, self.document(flushed_only=True), fsync=False)
        except OSError as exc:
            stale = f'as of {since}' if since else 'none written'
            self.metadata_error = (
                f'metadata.yaml in {self.bag_dir} cannot be written '
                f'({os.strerror(exc.errno) if exc.errno else exc}): the one on disk is stale '
                f'({stale}); the data still goes into {self.current_file}')
            _remove_quietly(os.path.join(self.bag_dir, md.METADATA_FILE + '.tmp'))
            return False
        self.metadata_error = None
        self._checkpoint_time = time.strftime('%Y-%m-%dT%H:%M:%S')
        return True

    def _check_directory(self) -> None:
        """Raise BagGoneError if the bag directory was deleted or replaced.

        A directory that can no longer be written is noted in :attr:`metadata_error` at once
        (the data still goes into the open file).
        """
        if _identity(self.bag_dir) == self._dir_id:
            if self.metadata_error is None and not os.access(self.bag_dir, os.W_OK | os.X_OK):
                self.metadata_error = (
                    f'bag directory {self.bag_dir} is not writable: metadata.yaml cannot be '
                    f'updated (the one on disk is as of {self._checkpoint_time}); the data '
                    f'still goes into {self.current_file}')
            return
        self.status = 'failed'
        self.error = (f'bag directory {self.bag_dir} was deleted or replaced while recording '
                      f"(noticed at {time.strftime('%Y-%m-%dT%H:%M:%S')}): what was recorded "
                      'into it is gone, there is nothing to recover; recording stopped')
        self._drop_stream()
        raise BagGoneError(errno.ENOENT, self.error)

    # -- end -----------------------------------------------------------------------------
    def _finish_file(self) -> None:
        entry = md.file_entry(file_name(self.name, self._index), self._start, self._end,
                              self._n_file)
        for t in self.topics:
            t.count += t.file_count
            t.file_count = t.flushed_file_count = 0
        self._files.append(entry)
        try:
            # the rosbag2 metadata record, as rosbag2_storage_mcap's update_metadata() writes it
            doc = md.bag_metadata(self._files, [md.topic_entry(t.name, t.type, t.qos,
                                                               t.type_hash, t.count)
                                                for t in self.topics],
                                  {STATUS_KEY: 'finished'})
            self._mcap.add_metadata('rosbag2', {'serialized_metadata':
                                                md.serialized_for_mcap(doc)})
            self._mcap.finish()
            self._stream.flush()
            os.fsync(self._stream.fileno())
            self._stream.close()
        except OSError as exc:
            self._files.pop()
            raise self._failed(exc) from None
        self._stream = None
        self._mcap = None
        self._n_file = 0

    def close(self) -> str:
        """Finish the current file (summary) and write the final metadata.yaml."""
        if self._stream is None:
            return self.bag_dir
        self._check_directory()
        self._finish_file()
        self.status = 'finished'
        try:
            md.write(self.bag_dir, self.document())
        except OSError as exc:
            _remove_quietly(os.path.join(self.bag_dir, md.METADATA_FILE + '.tmp'))
            stale = self._checkpoint_time or 'never written'
            raise BagWriteError(exc.errno, (
                f'the data files of {self.bag_dir} are complete, but its metadata.yaml cannot '
                f'be written ({exc.strerror}): the one there is stale (as of {stale}, status '
                'recording); once the directory is writable, `caster-bench recover '
                f'{self.bag_dir}` writes a complete bag from the files')) from None
        return self.bag_dir

    def _drop_stream(self) -> bool:
        """Close the open file (errors ignored) and forget it; True if one was open."""
        stream, self._stream, self._mcap = self._stream, None, None
        if stream is None:
            return False
        try:
            stream.close()
        except OSError:
            pass
        return True

    def _stopped(self, errno_: int) -> BagWriteError:
        """Write the metadata of a recording that stopped (if it can); the error to raise."""
        try:
            md.write(self.bag_dir, self.document())
        except OSError as md_exc:
            _remove_quietly(os.path.join(self.bag_dir, md.METADATA_FILE + '.tmp'))
            self.error += (f'; metadata.yaml could not be updated ({os.strerror(md_exc.errno)}'
                           '): it still says recording, as of its last checkpoint')
        return BagWriteError(errno_, self.error)

    def _open_failed(self, path: str, index: int, exc: OSError) -> BagWriteError:
        """Remove what there is of a new file that could not be started; say so."""
        if self._drop_stream():
            _remove_quietly(path)
        if index == 0:   # at the start: nothing recorded yet
            return BagWriteError(exc.errno, f'cannot write {path!r}: {exc.strerror}')
        self.status = 'failed'
        self.error = (f'cannot start the next file {path} ({exc.strerror}) at '
                      f"{time.strftime('%Y-%m-%dT%H:%M:%S')}: recording stopped; the files "
                      'before it are complete')
        return self._stopped(exc.errno)

    def _failed(self, exc: OSError) -> BagWriteError:
        """Cut the current file back to its last flush after a failed write (readable)."""
        reason = os.strerror(exc.errno) if exc.errno else str(exc)
        path = self.current_file
        self.status = 'failed'
        if _identity(self.bag_dir) != self._dir_id:
            try:
                self._check_directory()
            except BagGoneError as gone:
                return gone
        self.error = (f'writing {path} failed ({reason}) at '
                      f"{time.strftime('%Y-%m-%dT%H:%M:%S')}: recording stopped; the files "
                      'hold what was flushed before, `caster-bench recover '
                      f'{self.bag_dir} -o DIR` (on a disk with room) writes them as a '
                      'complete bag')
        if self._drop_stream():
            try:
                os.truncate(path, self._flushed[0])
            except OSError:
                pass
            # keep the flushed part of the current file in the metadata
            _, start, end = self._flushed
            n = sum(t.flushed_file_count for t in self.topics)
            for t in self.topics:
                t.count += t.flushed_file_count
                t.file_count = t.flushed_file_count = 0
            self._files.append(md.file_entry(file_name(self.name, self._index), start, end, n))
        return self._stopped(exc.errno)

    @property
    def failed(self) -> bool:
        """Tell whether a write failed."""
        return self.status == 'failed'


def _identity(path: str) -> tuple[int, int] | None:
    """(device, inode) of ``path``, None if it is not there."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino


def _remove_quietly(path: str) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


__all__ = ['BagWriter', 'BagError', 'BagExistsError', 'BagGoneError', 'BagWriteError',
           'SchemaError', 'file_name', 'STATUS_KEY']
