"""Reading a user's file, bounded in time and memory: one place for every command and reader.

Every file a user names (a parameter file, a mass table, a record, a bench JSON, a bag's
``metadata.yaml``) is read through these functions, so that no input can hang a command or
exhaust its memory:

* only a regular file is read: a FIFO, a device or a socket is refused at once (it is
  opened without blocking and checked with ``fstat`` before a byte is read, so a FIFO
  nobody writes to cannot hang the reader);
* the size is bounded (``limit`` bytes, per kind of file); a larger file is refused, a file
  that grows while it is read stops at the limit;
* text must be UTF-8 (a binary file is refused naming the first byte that is not);
* YAML is loaded with bounded nesting and a bounded number of nodes *after* aliases are
  expanded, so an alias bomb ("billion laughs") or 100,000 nested brackets is refused in
  milliseconds instead of taking minutes and gigabytes; a number with more digits than
  Python converts is refused, not a traceback;
* JSON the same way (no NaN or Infinity: JSON has neither).

Every defect is an :class:`InputFileError`, a ParameterError whose message is one line
naming the option, the file and what is wrong (the command line exits with status 2).
"""

from __future__ import annotations

import errno
import json
import os
import stat
import sys

import yaml

from caster_sim.physics.params import ParameterError

KIB, MIB = 1 << 10, 1 << 20
YAML_LIMIT = 1 * MIB            # parameter files: a few kB in practice
YAML_MAX_DEPTH = 64             # nesting of mappings and sequences
YAML_MAX_NODES = 100_000        # nodes with every alias expanded
JSON_LIMIT = 16 * MIB
_CHUNK = 1 * MIB
_KINDS = ((stat.S_ISFIFO, 'a FIFO (named pipe)'), (stat.S_ISCHR, 'a character device'),
          (stat.S_ISBLK, 'a block device'), (stat.S_ISSOCK, 'a socket'),
          (stat.S_ISDIR, 'a folder'))


class InputFileError(ParameterError):
    """A user's file that cannot be read as asked: one line naming the file and the defect."""


def _name(what: str, path) -> str:
    return f'{what} {str(path)!r}' if what else repr(str(path))


def size_text(n: int) -> str:
    """Return ``n`` bytes as text: 512 B, 1.5 KiB, 16 MiB."""
    for unit, k in (('GiB', 1 << 30), ('MiB', MIB), ('KiB', KIB)):
        if n >= k:
            return f'{n / k:.3g} {unit}'
    return f'{n} B'


def open_regular(path, what: str = '') -> int:
    """Open ``path`` for reading, never blocking; return the descriptor of a regular file.

    A FIFO, a device, a socket or a folder is refused (InputFileError) before anything is
    read from it.
    """
    name = _name(what, path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC | os.O_NOCTTY)
    except FileNotFoundError:
        raise InputFileError(f'{name}: no such file') from None
    except PermissionError:
        raise InputFileError(f'{name} is not readable (permission denied)') from None
    except OSError as exc:
        if exc.errno == errno.ENXIO:        # a socket, or a FIFO opened for writing only
            raise InputFileError(f'{name} is not a regular file (a socket or a FIFO); give '
                                 'a file') from None
        raise InputFileError(f'{name}: cannot open it ({exc.strerror})') from None
    try:
        mode = os.fstat(fd).st_mode
    except OSError as exc:
        os.close(fd)
        raise InputFileError(f'{name}: cannot read it ({exc.strerror})') from None
    if not stat.S_ISREG(mode):
        os.close(fd)
        kind = next((k for test, k in _KINDS if test(mode)), 'not a regular file')
        raise InputFileError(f'{name} is {kind}, not a regular file; give a file')
    return fd


def _open_bounded(path, what: str, limit: int) -> int:
    """Return the descriptor of the regular file ``path`` if it is at most ``limit`` bytes."""
    fd = open_regular(path, what)
    size = os.fstat(fd).st_size
    if size > limit:
        os.close(fd)
        raise InputFileError(f'{_name(what, path)} is {size_text(size)}, larger than the limit '
                             f'{size_text(limit)} for this file')
    return fd


def read_bytes(path, what: str = '', limit: int = YAML_LIMIT) -> bytes:
    """Return the bytes of the regular file ``path``, at most ``limit`` (else InputFileError)."""
    name = _name(what, path)
    fd = _open_bounded(path, what, limit)
    try:
        parts, got = [], 0
        while True:
            block = os.read(fd, min(_CHUNK, limit + 1 - got))
            if not block:
                break
            parts.append(block)
            got += len(block)
            if got > limit:
                raise InputFileError(f'{name} grew beyond the limit {size_text(limit)} '
                                     'while it was read')
    except OSError as exc:
        raise InputFileError(f'{name}: cannot read it ({exc.strerror})') from None
    finally:
        os.close(fd)
    return b''.join(parts)


def _decode(data: bytes, name: str) -> str:
    nul = data.find(b'\0')
    if nul >= 0:
        raise InputFileError(f'{name} is not a text file (a NUL byte at offset {nul})')
    try:
        return data.decode('utf-8-sig')
    except UnicodeDecodeError as exc:
        raise InputFileError(f'{name} is not a UTF-8 text file (byte 0x{data[exc.start]:02x} '
                             f'at offset {exc.start})') from None


def read_text(path, what: str = '', limit: int = YAML_LIMIT) -> str:
    """Return the UTF-8 text of the regular file ``path`` (at most ``limit`` bytes)."""
    return _decode(read_bytes(path, what, limit), _name(what, path))


def iter_lines(path, what: str = '', limit: int = 128 * MIB):
    """Yield the lines of the UTF-8 text file ``path`` (with their end), streaming.

    At most ``limit`` bytes are read: memory stays that of one line, time that of the
    limit. The last line lacks its line break when the file does not end with one.
    """
    name = _name(what, path)
    fd = _open_bounded(path, what, limit)
    try:
        with os.fdopen(fd, 'rb', closefd=True) as f:
            fd = None
            got, offset = 0, 0
            first = True
            for raw in f:
                got += len(raw)
                if got > limit:
                    raise InputFileError(f'{name} grew beyond the limit {size_text(limit)} '
                                         'while it was read')
                nul = raw.find(b'\0')
                if nul >= 0:
                    raise InputFileError(f'{name} is not a text file (a NUL byte at offset '
                                         f'{offset + nul})')
                try:
                    line = raw.decode('utf-8-sig' if first else 'utf-8')
                except UnicodeDecodeError as exc:
                    raise InputFileError(f'{name} is not a UTF-8 text file (byte '
                                         f'0x{raw[exc.start]:02x} at offset '
                                         f'{offset + exc.start})') from None
                first = False
                offset += len(raw)
                yield line
    except OSError as exc:
        raise InputFileError(f'{name}: cannot read it ({exc.strerror})') from None
    finally:
        if fd is not None:
            os.close(fd)


# --- YAML ------------------------------------------------------------------------------

class YamlLimit(yaml.YAMLError):
    """A document beyond the loader's bounds (nesting, expanded size, a refused alias)."""


class _BoundedLoader(yaml.SafeLoader):
    """yaml.SafeLoader that counts nesting and the nodes of the document, aliases expanded.

    The size of a node (itself plus its children, an alias counting the whole node it
    names) is known when the node is composed, so an alias bomb is refused as soon as
    one of its levels exceeds the bound, after work proportional to the text only.
    """

    max_depth = YAML_MAX_DEPTH
    max_nodes = YAML_MAX_NODES

    def __init__(self, stream, aliases: bool = True):
        super().__init__(stream)
        self._depth = 0
        self._sizes: dict[int, int] = {}
        self._aliases = aliases

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > self.max_depth:
                mark = self.peek_event().start_mark
                raise YamlLimit(f'nested more than {self.max_depth} levels deep (at line '
                                f'{mark.line + 1})')
            if not self._aliases and self.check_event(yaml.AliasEvent):
                mark = self.peek_event().start_mark
                raise YamlLimit(f'YAML aliases (*name) are not supported here (at line '
                                f'{mark.line + 1})')
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        size = self._sizes.get(id(node))
        if size is None:
            if isinstance(node, yaml.SequenceNode):
                size = 1 + sum(self._sizes.get(id(c), 1) for c in node.value)
            elif isinstance(node, yaml.MappingNode):
                size = 1 + sum(self._sizes.get(id(k), 1) + self._sizes.get(id(v), 1)
                               for k, v in node.value)
            else:
                size = 1
            self._sizes[id(node)] = size
        if size > self.max_nodes:
            raise YamlLimit(f'more than {self.max_nodes:,} values once its aliases are '
                            f'expanded (an alias bomb?) (at line {node.start_mark.line + 1})')
        return node


def load_yaml(text: str, name: str = 'the file'):
    """Parse the YAML document ``text`` within the bounds of the module doc.

    ``name`` (e.g. ``--params 'x.yaml'``) starts the one-line InputFileError.
    """
    loader = _BoundedLoader(text)
    try:
        return loader.get_single_data()
    except YamlLimit as exc:
        raise InputFileError(f'{name}: refused: {exc}') from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        problem = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
        raise InputFileError(f'{name}: not valid YAML{where} ({problem})') from None
    except ValueError as exc:       # an integer of more digits than int() converts
        raise InputFileError(f'{name}: not valid YAML ({_digits(exc)})') from None
    finally:
        loader.dispose()


def compose_yaml(text: str, aliases: bool = True):
    """Compose the YAML document ``text`` to its node tree within the bounds of the module doc.

    ``aliases=False`` refuses an alias where it stands. Raises YamlLimit past the bounds,
    yaml.YAMLError for text that is not YAML.
    """
    loader = _BoundedLoader(text, aliases)
    try:
        return loader.get_single_node()
    finally:
        loader.dispose()


def load_yaml_file(path, what: str = '', limit: int = YAML_LIMIT):
    """Read and parse the YAML file ``path`` within the bounds of the module doc."""
    return load_yaml(read_text(path, what, limit), _name(what, path))


# --- JSON ------------------------------------------------------------------------------

def _no_constant(text: str):
    raise ValueError(f'{text} is not a JSON number (JSON has no NaN or Infinity)')


def _finite_float(text: str) -> float:
    x = float(text)
    if x in (float('inf'), float('-inf')):
        raise ValueError(f'{_clip(text)} is too large for a floating-point number')
    return x


def load_json(text: str, name: str = 'the file'):
    """Parse the JSON ``text``: every number finite, no NaN or Infinity.

    Nesting deeper than the interpreter's recursion limit (about 1,000 levels) is refused.
    """
    try:
        return json.loads(text, parse_constant=_no_constant, parse_float=_finite_float)
    except RecursionError:
        raise InputFileError(f'{name}: refused: nested too deeply') from None
    except ValueError as exc:
        raise InputFileError(f'{name}: not valid JSON ({_digits(exc)})') from None


def load_json_file(path, what: str = '', limit: int = JSON_LIMIT):
    """Read and parse the JSON file ``path`` within the bounds of :func:`load_json`."""
    return load_json(read_text(path, what, limit), _name(what, path))


def _clip(text: str, n: int = 40) -> str:
    return text if len(text) <= n else f'{text[:n]}... ({len(text)} characters)'


def _short(exc: Exception) -> str:
    return _clip(' '.join(str(exc).split()), 160)


def _digits(exc: Exception) -> str:
    if 'Exceeds the limit' in str(exc):           # int()'s guard against huge numbers
        return f'a number with more than {sys.get_int_max_str_digits()} digits'
    return _short(exc)
