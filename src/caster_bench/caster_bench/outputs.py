"""Writing what a command produces: whole or not at all, and never over a user's own file.

One helper for every writer of the commands (CSV, JSON, YAML, PNG/PDF/SVG, recover's bag,
the report):

* :func:`new_file` writes to a temporary file in the same folder and moves it to its name
  only once it is complete (and on disk): an interrupted command (Ctrl-C, SIGTERM, a full
  disk, an exception) leaves no half-written file under the final name, and removes its
  temporary file. Without ``replace`` the final name is taken atomically only if it is
  still free (a hard link), so a file that appeared meanwhile is not replaced either;
* :func:`new_dir` does the same for a folder (recover's bag);
* :class:`OutputFolder` is a command's output folder (``--out DIR``, ``--plot DIR``): it
  replaces a file there only if that file is the command's own earlier output, unchanged
  since (recorded with its SHA-256 in the folder's ``.caster-bench-outputs.json``). Any
  other file of the same name is the user's: it is refused with one line naming it,
  before the command starts its work (:meth:`OutputFolder.check`) and again when the file
  is written;
* :func:`check_path` refuses a path the system cannot take (empty, a NUL byte, a name
  longer than the file system's limit) with one line.

A write that fails (a full disk, a folder made read-only meanwhile) raises
:class:`OutputError`: one line naming the final file and the reason.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

from caster_sim.physics.params import ParameterError
from caster_sim.user_files import InputFileError, load_json, read_text

MANIFEST = '.caster-bench-outputs.json'
_TMP_SUFFIX = '.caster-bench.tmp'
_NAME_MAX = 255          # bytes of one path component (Linux file systems)
_PATH_MAX = 4095         # bytes of a whole path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_MODE_FILE = 0o666 & ~_umask()
_MODE_DIR = 0o777 & ~_umask()


class OutputError(OSError):
    """A command's output could not be written: one line naming the file and the reason."""


def _fail(path, exc: OSError) -> OutputError:
    reason = exc.strerror or type(exc).__name__
    return OutputError(exc.errno, f'cannot write {str(path)!r}: {reason}; nothing was left '
                                  'under that name')


def check_path(text: str, option: str = '') -> Path:
    """Return ``text`` as a Path, or a ParameterError if no file can have that name."""
    head = f'{option} ' if option else ''
    if not text or '\0' in text:
        raise ParameterError(f'{head}{text!r} is not a path')
    raw = os.fsencode(text)
    if len(raw) > _PATH_MAX:
        raise ParameterError(f'{head}{text[:40]!r}...: the path is {len(raw)} bytes long, '
                             f'more than the limit {_PATH_MAX}')
    for part in raw.split(b'/'):
        if len(part) > _NAME_MAX:
            name = os.fsdecode(part)
            raise ParameterError(f'{head}{text[:40]!r}...: the name {name[:20]!r}... is '
                                 f'{len(part)} bytes long, more than the limit {_NAME_MAX} '
                                 'of a file name')
    return Path(text)


def _tmp_name(path: Path) -> str:
    # bounded: a 255-byte final name still gets a temporary name the system accepts
    return f'.{path.name[:80]}.'


def _publish(tmp: str, path: Path, replace: bool) -> None:
    if replace:
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path)               # atomic, and fails if the name is taken
    except FileExistsError:
        raise ParameterError(f'{str(path)!r} exists already (it appeared while the command '
                             'ran) and is never overwritten') from None
    except OSError as exc:
        if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EXDEV, errno.EMLINK):
            raise
        if os.path.lexists(path):        # no hard links here: check, then rename
            raise ParameterError(f'{str(path)!r} exists already and is never '
                                 'overwritten') from None
        os.rename(tmp, path)
        return
    os.unlink(tmp)


@contextlib.contextmanager
def _publishing(path, cleanup):
    """Run the block: an OSError is an OutputError naming ``path``; unless done, ``cleanup()``."""
    done = False
    try:
        yield
        done = True
    except OSError as exc:
        if isinstance(exc, OutputError):
            raise
        raise _fail(path, exc) from None
    finally:
        if not done:
            cleanup()


def _unlink(path) -> None:
    with contextlib.suppress(OSError):
        os.unlink(path)


@contextlib.contextmanager
def new_file(path, mode: str = 'w', replace: bool = False, **open_kw):
    """Open a temporary file beside ``path``; when the block ends, move it to ``path``.

    ``replace``: an existing ``path`` is replaced (the caller decided it may be); else it
    is refused (ParameterError). On any exception (Ctrl-C and SIGTERM too) the temporary
    file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=_tmp_name(path), suffix=_TMP_SUFFIX)
    except OSError as exc:
        raise _fail(path, exc) from None
    with _publishing(path, lambda: _unlink(tmp)):
        os.fchmod(fd, _MODE_FILE)
        with os.fdopen(fd, mode, **open_kw) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        _publish(tmp, path, replace)


def write_text(path, text: str, replace: bool = False) -> Path:
    """Write ``text`` (UTF-8) to ``path`` whole or not at all (see :func:`new_file`)."""
    with new_file(path, 'w', replace=replace, encoding='utf-8', newline='') as f:
        f.write(text)
    return Path(path)


def replace_whole(path, text: str) -> None:
    """Write ``text`` to ``path`` whole or not at all, replacing it (a file the caller owns)."""
    write_text(path, text, replace=True)


def save_figure(fig, path, replace: bool = False, dpi=None) -> Path:
    """Lay out ``fig``, write it whole to ``path`` (its suffix is the format) and close it."""
    import matplotlib.pyplot as plt
    path = Path(path)
    try:
        fig.tight_layout()
        with new_file(path, 'wb', replace=replace) as f:
            fig.savefig(f, format=path.suffix.lstrip('.').lower() or 'png', dpi=dpi)
    finally:
        plt.close(fig)
    return path


@contextlib.contextmanager
def new_dir(path):
    """Yield a temporary folder beside ``path``; when the block ends, rename it to ``path``.

    ``path`` must not exist (ParameterError, also if it appeared meanwhile). On any
    exception the temporary folder and everything in it are removed.
    """
    path = Path(path)
    try:
        tmp = tempfile.mkdtemp(dir=path.parent, prefix=_tmp_name(path), suffix=_TMP_SUFFIX)
        os.chmod(tmp, _MODE_DIR)
    except OSError as exc:
        raise _fail(path, exc) from None
    with _publishing(path, lambda: shutil.rmtree(tmp, ignore_errors=True)):
        yield Path(tmp)
        if os.path.lexists(path):
            raise ParameterError(f'{str(path)!r} exists already (it appeared while the '
                                 'command ran) and is never overwritten')
        os.rename(tmp, path)


def sha256(path) -> str | None:
    """Return the SHA-256 of the regular file ``path`` (None if it cannot be read)."""
    h = hashlib.sha256()
    try:
        with open(path, 'rb') as f:
            for block in iter(lambda: f.read(1 << 20), b''):
                h.update(block)
    except OSError:
        return None
    return h.hexdigest()


class OutputFolder:
    """A command's output folder: its own earlier files are replaced, nobody else's.

    ``option`` names the folder in messages (``--plot``), ``command`` the writer recorded
    in the manifest. ``adopt`` ({name: sha256}) names files that count as the command's
    own without being in the manifest (report: the figures its own earlier report shows).
    """

    def __init__(self, path, option: str, command: str, adopt: dict | None = None):
        self.path = Path(path)
        self.option = option
        self.command = command
        self.adopt = dict(adopt or {})

    def _manifest(self) -> dict:
        try:
            doc = load_json(read_text(self.path / MANIFEST, '', 1 << 20))
        except InputFileError:
            return {}
        files = doc.get('files') if isinstance(doc, dict) else None
        return {k: v for k, v in files.items() if isinstance(k, str) and isinstance(v, dict)} \
            if isinstance(files, dict) else {}

    def owned(self, name: str) -> bool:
        """Tell whether ``name`` is this tool's earlier output, unchanged since it wrote it."""
        target = self.path / name
        if not target.is_file() or target.is_symlink():
            return False
        digest = sha256(target)
        entry = self._manifest().get(name, {})
        return digest is not None and digest in (entry.get('sha256'), self.adopt.get(name))

    def check(self, names) -> None:
        """Refuse (ParameterError) if one of ``names`` is a user's file or a folder here."""
        for name in names:
            target = self.path / name
            if os.path.lexists(target) and (target.is_dir() and not target.is_symlink()):
                raise ParameterError(f'{self.option} {str(self.path)!r}: {name!r} there is a '
                                     'folder; give another folder')
            if os.path.lexists(target) and not self.owned(name):
                raise ParameterError(
                    f'{self.option} {str(self.path)!r}: {str(target)!r} exists and is not an '
                    f'output caster-bench wrote there (or it was changed since); it is never '
                    'overwritten: remove it or give another folder')

    def prepare(self) -> Path:
        """Create the folder if needed; return it."""
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise _fail(self.path, exc) from None
        return self.path

    @contextlib.contextmanager
    def open(self, name: str, mode: str = 'w', **open_kw):
        """Write ``name`` in the folder whole (:func:`new_file`), recorded as this tool's.

        A folder this call created is removed again if the write fails and left it empty.
        """
        self.check([name])
        created = not self.path.exists()
        self.prepare()
        target = self.path / name
        try:
            with new_file(target, mode, replace=os.path.lexists(target), **open_kw) as f:
                yield f
            self._record(name)
        except BaseException:
            if created:
                with contextlib.suppress(OSError):
                    self.path.rmdir()            # only if empty
            raise

    def write_text(self, name: str, text: str) -> Path:
        """Write the text file ``name`` (UTF-8) whole; return its path."""
        with self.open(name, 'w', encoding='utf-8', newline='') as f:
            f.write(text)
        return self.path / name

    def save_figure(self, fig, name: str, dpi=None) -> Path:
        """Write the figure ``name`` (its suffix is the format) whole; return its path."""
        import matplotlib.pyplot as plt
        try:
            fig.tight_layout()
            fmt = Path(name).suffix.lstrip('.').lower() or 'png'
            with self.open(name, 'wb') as f:
                fig.savefig(f, format=fmt, dpi=dpi)
        finally:
            plt.close(fig)
        return self.path / name

    def _record(self, name: str) -> None:
        files = self._manifest()
        files[name] = {'sha256': sha256(self.path / name), 'command': self.command}
        doc = {'about': 'files caster-bench wrote in this folder; it replaces only these, '
                        'and only while unchanged', 'files': files}
        write_text(self.path / MANIFEST, json.dumps(doc, indent=1, sort_keys=True) + '\n',
                   replace=True)
