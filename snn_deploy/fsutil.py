"""Writing outputs: atomic files, claimed output directories, atomic replacement, sha256.

Every command that writes goes through here, so the rules hold everywhere:

- A file appears complete or not at all: it is written to a hidden temporary sibling and renamed
  over its path. Its mode is what ``open()`` would give (``0666 & ~umask``), not mkstemp's 0600;
  a directory's is ``0777 & ~umask``. A symbolic link at the output path is refused (never
  followed). A missing parent directory, an unwritable one or a full disk is a ``UserError``
  naming the path.
- An output directory is *claimed* before any work (:func:`claim_output_dir`): never ``/``, the
  home directory, the current directory or one of its parents; never a path that is, contains or
  lies inside one of the command's inputs (with or without ``--force``); an existing non-empty
  directory only with ``--force`` and only when its record (:data:`OUTPUT_RECORD`, written by
  the claim when it installs an output) says the same command wrote it and it holds nothing
  the record does not list: a user's file put there, or an input kept there, makes it refuse,
  naming the file. The commands name their own kind of output; this module knows none of
  them. The claim holds a lock (``.NAME.lock`` beside it, created with ``O_EXCL |
  O_NOFOLLOW``: a symbolic link there is refused, never followed), so a second command writing
  the same output fails at once; :func:`output_lock` does the same for a single output file.
- The new directory is built in a hidden sibling and swapped into place atomically
  (``renameat2(RENAME_EXCHANGE)`` on Linux; elsewhere the old directory is kept aside until the
  new one is in place, and put back on failure). Signals are held off during the swap
  (:func:`signals_held`, which writers of native files use too).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import shutil
import signal
import stat
import tempfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from snn_deploy.errors import UserError

_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: what ``--plot`` writes (matplotlib picks the format from the suffix)
PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def umask() -> int:
    """The process's umask (read without changing it for longer than a call)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def sha256_file(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(chunk), b""):
            h.update(block)
    return h.hexdigest()


def _os_error(path: Path, exc: OSError, doing: str) -> UserError:
    if exc.errno == errno.ENOSPC:
        return UserError(f"{path}: no space left on the device while {doing}")
    if exc.errno == errno.EDQUOT:
        return UserError(f"{path}: disk quota exceeded while {doing}")
    if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return UserError(f"{path}: permission denied while {doing}")
    return UserError(f"{path}: {exc.strerror or exc} while {doing}")


# --- files --------------------------------------------------------------------------------------


#: the largest text input read whole (recipes, targets, labels, calib, splits, sensor files)
MAX_TEXT_BYTES = 64 << 20

_KIND_NAMES = {
    stat.S_IFDIR: "a directory",
    stat.S_IFIFO: "a FIFO",
    stat.S_IFCHR: "a character device",
    stat.S_IFBLK: "a block device",
    stat.S_IFSOCK: "a socket",
}


def _open_input(path: Path, what: str) -> int:
    """An open descriptor on a regular input file; anything else is a ``UserError`` naming it.

    Opened non-blocking, then checked with ``fstat``: a FIFO or a device is refused at once instead
    of blocking on a writer or reading ``/dev/zero`` without end, and there is no window between
    the check and the read."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except IsADirectoryError as exc:
        raise UserError(f"{path}: is a directory, not a {what}") from exc
    except OSError as exc:
        raise UserError(f"{path}: cannot read {what} ({exc.strerror or exc})") from exc
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        kind = _KIND_NAMES.get(stat.S_IFMT(mode), "not a regular file")
        raise UserError(f"{path}: is {kind}, not a {what} (inputs must be regular files)")
    return fd


def check_input_file(path: str | os.PathLike, what: str = "file") -> Path:
    """``path`` if it is a regular, readable file (binary readers: numpy, HDF5, point clouds)."""
    path = Path(path)
    os.close(_open_input(path, what))
    return path


def read_bytes(
    path: str | os.PathLike, what: str = "file", max_bytes: int = MAX_TEXT_BYTES
) -> bytes:
    """A regular input file's bytes, refused by name when it is larger than ``max_bytes``."""
    path = Path(path)
    fd = _open_input(path, what)
    with os.fdopen(fd, "rb") as fh:
        size = os.fstat(fh.fileno()).st_size
        if size > max_bytes:
            raise UserError(
                f"{path}: {what} of {size} bytes is larger than the {max_bytes} allowed"
            )
        try:
            data = fh.read(max_bytes + 1)
        except OSError as exc:
            raise UserError(f"{path}: cannot read {what} ({exc.strerror or exc})") from exc
    if len(data) > max_bytes:  # grew while read
        raise UserError(f"{path}: {what} is larger than the {max_bytes} bytes allowed")
    return data


def read_text(path: str | os.PathLike, what: str = "file", max_bytes: int = MAX_TEXT_BYTES) -> str:
    """A user's text file as UTF-8 (a leading BOM dropped); unreadable, binary, oversized or
    non-regular input is a ``UserError`` naming it."""
    path = Path(path)
    data = read_bytes(path, what, max_bytes)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise UserError(
            f"{path}: not a text {what} (byte 0x{data[exc.start]:02x} at offset {exc.start} is "
            "not UTF-8)"
        ) from None
    if "\x00" in text:
        raise UserError(
            f"{path}: not a text {what} (holds NUL bytes at offset {text.index(chr(0))})"
        )
    return text


def check_output_file(
    path: str | os.PathLike,
    suffixes: Iterable[str] | None = None,
    inputs: Iterable[str | os.PathLike | None] = (),
    option: str = "output",
) -> Path:
    """Refuse, before any work, an output file that cannot be written where it is asked for:
    a missing parent directory, an existing directory or symbolic link, an unsupported suffix,
    or a path that is or lies inside one of ``inputs``. Returns the path."""
    path = Path(path)
    if suffixes is not None:
        allowed = sorted({s.lower() for s in suffixes})
        if path.suffix.lower() not in allowed:
            raise UserError(
                f"{path}: {option} must end in one of {', '.join(allowed)} "
                f"(got {path.suffix or 'no extension'!r})"
            )
    if path.is_symlink():
        raise UserError(f"{path}: is a symbolic link; {option} writes only plain files")
    if path.is_dir():
        raise UserError(f"{path}: is a directory; {option} names a file to write")
    parent = path.parent
    if not parent.is_dir():
        raise UserError(f"{parent}: no such directory for {option} {path.name}")
    if not os.access(parent, os.W_OK):
        raise UserError(f"{parent}: not writable (for {option} {path.name})")
    _refuse_inputs(path, inputs, option)
    return path


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, mode: int | None = None) -> Iterator[Path]:
    """Yield a hidden temporary path beside ``path`` for a writer that wants a file name
    (matplotlib, h5py, torch); on success it becomes ``path`` (mode ``0666 & ~umask`` unless
    ``mode``), on any failure it is removed."""
    path = Path(path)
    if path.is_symlink():
        raise UserError(f"{path}: is a symbolic link; refusing to write through it")
    if not path.parent.is_dir():
        raise UserError(f"{path.parent}: no such directory for {path.name}")
    tmp: Path | None = None
    try:
        with signals_held():  # a signal between mkstemp and the assignment would orphan it
            try:
                fd, tmp_name = tempfile.mkstemp(
                    dir=path.parent, prefix=f".{path.name}.", suffix=f".part{path.suffix}"
                )
            except OSError as exc:
                raise _os_error(path, exc, "creating a temporary file") from exc
            os.close(fd)
            tmp = Path(tmp_name)
        yield tmp
        os.chmod(tmp, (0o666 & ~umask()) if mode is None else mode)
        os.replace(tmp, path)
    except OSError as exc:
        _unlink(tmp)
        raise _os_error(path, exc, "writing") from exc
    except BaseException:
        _unlink(tmp)
        raise


def _unlink(path: Path | None) -> None:
    if path is not None:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def atomic_write(path: str | os.PathLike, data: bytes | str, mode: int | None = None) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` atomically; see :func:`atomic_path`."""
    payload = data.encode() if isinstance(data, str) else data
    path = Path(path)
    with atomic_path(path, mode) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(payload)
    return path


class NewFiles:
    """New files written as one output: all of them, or (on any failure, a full disk, a signal)
    none, with the directories made for them. See :func:`new_files`."""

    def __init__(self) -> None:
        self.files: list[Path] = []
        self.dirs: list[Path] = []

    def add(self, path: str | os.PathLike) -> Path:
        """Register ``path`` before writing it (it must not exist); the missing directories on
        its way are made now and removed with it on failure."""
        path = Path(path)
        if path.exists() or path.is_symlink():
            raise UserError(f"{path}: exists; refusing to overwrite it")
        missing = []
        for parent in path.parents:
            if parent.exists():
                break
            missing.append(parent)
        for d in reversed(missing):
            make_dirs(d)
            self.dirs.append(d)
        self.files.append(path)
        return path

    def remove(self) -> None:
        for path in reversed(self.files):
            _unlink(path)
        for d in reversed(self.dirs):
            with contextlib.suppress(OSError):
                d.rmdir()  # only if empty: never a file someone else put there meanwhile


@contextlib.contextmanager
def new_files() -> Iterator[NewFiles]:
    """Write several new files (``baseline convert-labels``) all or none: register each with
    ``add`` before writing it; on any exception every registered file and made directory is
    removed."""
    files = NewFiles()
    try:
        yield files
    except BaseException:
        with signals_held():
            files.remove()
        raise


def save_figure(fig, path: str | os.PathLike, **savefig_kwargs) -> Path:
    """``fig.savefig`` atomically (a failed or interrupted save leaves no partial file)."""
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, **savefig_kwargs)
    return path


def make_dirs(path: str | os.PathLike) -> Path:
    """``mkdir -p`` whose directories get the umask's mode; an OSError becomes a UserError."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError as exc:
        raise UserError(f"{path}: exists and is not a directory") from exc
    except OSError as exc:
        raise _os_error(path, exc, "creating the directory") from exc
    return path


# --- what an output directory is ----------------------------------------------------------------

#: the record each claimed output directory carries: which command wrote it and every path in it
OUTPUT_RECORD = ".snn-deploy-output.json"
_RECORD_FORMAT = "snn-deploy.output"
#: the largest record read back (a dataset of 100 000 frames lists about 8 MB of names)
_MAX_RECORD_BYTES = 64 << 20


def _listing(root: Path) -> tuple[list[str], list[str]]:
    """(files, directories) under ``root`` as sorted POSIX relative paths, the record excluded;
    a symbolic link counts as a file (it is never followed)."""
    files, dirs = [], []
    for dirpath, dirnames, filenames in os.walk(root):
        rel = Path(dirpath).relative_to(root)
        for name in dirnames:
            path = Path(dirpath) / name
            (files if path.is_symlink() else dirs).append((rel / name).as_posix())
        files.extend((rel / name).as_posix() for name in filenames)
    files = [f for f in files if f != OUTPUT_RECORD]
    return sorted(files), sorted(dirs)


def write_record(root: Path, kind: str, what: str) -> None:
    """Record in ``root`` that ``kind`` (``what``) wrote it, with every path it holds now."""
    files, dirs = _listing(root)
    doc = {"format": _RECORD_FORMAT, "kind": kind, "what": what, "files": files, "dirs": dirs}
    atomic_write(root / OUTPUT_RECORD, json.dumps(doc, indent=1) + "\n")


@dataclass(frozen=True)
class Record:
    """What an earlier claimed output says of itself (see :func:`write_record`)."""

    kind: str
    what: str
    files: frozenset[str]
    dirs: frozenset[str]


def read_record(path: str | os.PathLike) -> Record | None:
    """The record of the output directory ``path``, or None where it has none (or a damaged one,
    which proves nothing)."""
    rec = Path(path) / OUTPUT_RECORD
    if rec.is_symlink() or not rec.is_file():
        return None
    try:
        doc = json.loads(read_text(rec, "output record", _MAX_RECORD_BYTES))
    except (UserError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("format") != _RECORD_FORMAT:
        return None
    kind, what = doc.get("kind"), doc.get("what")
    files, dirs = doc.get("files"), doc.get("dirs")
    if not (isinstance(kind, str) and isinstance(what, str)):
        return None
    if not all(isinstance(v, list) and all(isinstance(x, str) for x in v) for v in (files, dirs)):
        return None
    return Record(kind, what, frozenset(files), frozenset(dirs))


def foreign_paths(path: str | os.PathLike, record: Record) -> list[str]:
    """The paths in the output directory ``path`` that its record does not list (a user's file,
    an input placed there), or that changed kind (a listed file now a directory or a link)."""
    files, dirs = _listing(Path(path))
    found = {f for f in files if f not in record.files}
    found |= {d for d in dirs if d not in record.dirs}
    # a foreign directory is named, not each file in it
    return sorted(f for f in found if not any(p.as_posix() in found for p in Path(f).parents))


# --- claiming -----------------------------------------------------------------------------------


def _real(path: str | os.PathLike) -> Path:
    return Path(os.path.realpath(os.path.abspath(path)))


def _inside(a: Path, b: Path) -> bool:
    """``a`` is ``b`` or lies inside it (both resolved)."""
    return a == b or b in a.parents


def _refuse_inputs(out: Path, inputs: Iterable[str | os.PathLike | None], option: str) -> None:
    real = _real(out)
    for given in inputs:
        if given is None or not os.path.lexists(given):
            continue  # a packaged name ('default', 'edge'), or nothing there to lose
        inp = _real(given)
        if real == inp:
            how = "is"
        elif inp in real.parents:
            how = "lies inside"
        elif real in inp.parents:
            how = "contains"
        else:
            continue
        raise UserError(
            f"{out}: the {option} {how} the input {given}; writing it would change or replace "
            f"the input (with or without --force): choose another {option}"
        )


def _refuse_protected(out: Path, option: str) -> None:
    real = _real(out)
    home = _real(Path.home())
    cwd = _real(os.getcwd())
    if real == Path(real.anchor):
        raise UserError(f"{out}: refusing to use the root directory as the {option}")
    if _inside(home, real):
        raise UserError(f"{out}: refusing to use the home directory (or a parent) as the {option}")
    if _inside(cwd, real):
        raise UserError(
            f"{out}: refusing to use the current directory (or a parent) as the {option}: "
            "name a new directory inside it"
        )


@dataclass
class Claim:
    """An output directory claimed for writing: build in :attr:`tmp`, then :meth:`install`.

    Use as a context manager: on leaving, the lock is released and an uninstalled temporary
    directory is removed (on success, failure and KeyboardInterrupt alike)."""

    out: Path
    kind: str
    what: str = ""
    tmp: Path | None = None
    _lock: _Lock | None = None

    def __enter__(self) -> Claim:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def make_tmp(self) -> Path:
        """A fresh hidden sibling of the output (mode ``0777 & ~umask``) to build it in."""
        if self.tmp is None:
            with signals_held():  # a signal between mkdtemp and the assignment would orphan it
                try:
                    self.tmp = Path(
                        tempfile.mkdtemp(dir=self.out.parent, prefix=f".{self.out.name}.tmp-")
                    )
                except OSError as exc:
                    raise _os_error(self.out, exc, "creating a temporary directory") from exc
            os.chmod(self.tmp, 0o777 & ~umask())
        return self.tmp

    def install(self) -> Path:
        """Record what the finished temporary directory holds (:data:`OUTPUT_RECORD`, so that a
        later ``--force`` replaces only that) and swap it into place (atomically; see the
        module doc)."""
        if self.tmp is None:
            raise RuntimeError("install() before make_tmp()")
        write_record(self.tmp, self.kind, self.what)
        with signals_held():
            replace_dir(self.tmp, self.out)
            self.tmp = None
        return self.out

    def close(self) -> None:
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self.tmp = None
        if self._lock is not None:
            self._lock.release()
            self._lock = None


def claim_output_dir(
    out: str | os.PathLike,
    kind: str,
    force: bool = False,
    inputs: Iterable[str | os.PathLike | None] = (),
    option: str = "output directory",
    replace_own: bool = False,
    what: str | None = None,
) -> Claim:
    """Claim ``out`` for a new output of ``kind`` (the writing command's own name for its
    outputs, e.g. ``deploy``; ``what`` says it to a user, e.g. "a deployment (snn-deploy
    compile)"); see the module doc.

    ``inputs``: the command's input paths (files or directories; None and ``default`` are
    skipped). ``replace_own``: replace an earlier output of ``kind`` even without ``force``
    (``demo``'s behaviour). An existing output is replaced only when its record says ``kind``
    wrote it and it holds nothing the record does not list. Raises ``UserError`` saying what is
    in the way and what to do."""
    out = Path(out)
    what = what or f"an output of {kind}"
    _refuse_protected(out, option)
    _refuse_inputs(out, inputs, option)
    if out.is_symlink():
        raise UserError(f"{out}: is a symbolic link; name a real directory as the {option}")
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: exists and is not a directory")
    parent = out.parent
    if not parent.is_dir():
        raise UserError(f"{parent}: no such directory (for the {option} {out.name})")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UserError(f"{parent}: not writable (for the {option} {out.name})")
    lock = _Lock.acquire(parent / f".{out.name}.lock", out)
    try:
        if out.is_dir() and any(out.iterdir()):
            _check_replaceable(out, kind, what, force or replace_own, option)
    except BaseException:
        lock.release()
        raise
    return Claim(out=out, kind=kind, what=what, _lock=lock)


def _check_replaceable(out: Path, kind: str, what: str, force: bool, option: str) -> None:
    record = read_record(out)
    if record is None:
        raise UserError(
            f"{out}: exists, is not empty and is not {what} (no {OUTPUT_RECORD} of one); it is "
            f"left alone even with --force: remove it yourself or choose another {option}"
        )
    if record.kind != kind:
        raise UserError(
            f"{out}: holds {record.what}, not {what}; --force replaces only {what}: "
            f"choose another {option}"
        )
    if not force:
        raise UserError(
            f"{out}: exists and is not empty ({what}); use --force to replace it, "
            f"or choose another {option}"
        )
    foreign = foreign_paths(out, record)
    if foreign:
        # A link the user put there is the user's entry like a file (replacing the directory
        # would drop it); removing the link leaves what it points to alone, so say so.
        first = out / foreign[0]
        more = f" and {len(foreign) - 1} more" if len(foreign) > 1 else ""
        if first.is_symlink():
            raise UserError(
                f"{out}: holds the symbolic link {first} (to {os.readlink(first)}){more}, which "
                f"snn-deploy did not write there; an earlier output is replaced only when it "
                f"holds nothing else: remove the link (what it points to is not touched), move "
                f"it out of {out.name} or choose another {option}"
            )
        raise UserError(
            f"{out}: holds {first}{more}, which snn-deploy did not write there; "
            f"an earlier output is replaced only when it holds nothing else: move it out of "
            f"{out.name} or choose another {option}"
        )


class _Lock:
    """An exclusive ``flock`` on a lock file beside the output, removed on release.

    The file is created with ``O_EXCL | O_NOFOLLOW`` and an existing one opened with
    ``O_NOFOLLOW``: a symbolic link planted at its name is refused, never followed, so nothing is
    created or touched outside the output's directory. A lock file left by a killed command is
    taken over (its ``flock`` died with it)."""

    def __init__(self, path: Path, fd: int) -> None:
        self.path, self.fd = path, fd

    @classmethod
    def acquire(cls, path: Path, out: Path) -> _Lock:
        import fcntl

        flags = os.O_RDWR | os.O_NOFOLLOW | os.O_CLOEXEC
        while True:
            try:
                fd = os.open(path, flags | os.O_CREAT | os.O_EXCL, 0o666)
            except FileExistsError:
                try:
                    fd = os.open(path, flags | os.O_NONBLOCK)
                except FileNotFoundError:
                    continue  # released meanwhile: create it again
                except OSError as exc:
                    if exc.errno == errno.ELOOP or path.is_symlink():
                        raise UserError(
                            f"{path}: the lock of {out.name} is a symbolic link (not followed); "
                            "remove it and retry"
                        ) from None
                    raise _os_error(path, exc, "opening the lock file") from exc
            except OSError as exc:
                raise _os_error(path, exc, "creating the lock file") from exc
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                os.close(fd)
                raise UserError(f"{path}: the lock of {out.name} is not a regular file; remove it")
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise UserError(
                    f"{out}: another snn-deploy command is writing it now (lock {path.name}); "
                    "wait for it to finish or choose another output"
                ) from None
            # the holder before us may have removed the file after we opened it: retry then
            try:
                same = os.fstat(fd).st_ino == os.lstat(path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                return cls(path, fd)
            os.close(fd)

    def release(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)
        os.close(self.fd)


@contextlib.contextmanager
def output_lock(path: str | os.PathLike) -> Iterator[None]:
    """Hold the lock of the output file ``path`` (``.NAME.lock`` beside it, as for a directory)
    while a command writes it (``train -o``): a second writer fails at once."""
    path = Path(path)
    lock = _Lock.acquire(path.parent / f".{path.name}.lock", path)
    try:
        yield
    finally:
        lock.release()


# --- replacing ----------------------------------------------------------------------------------

_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _renameat2() -> Callable | None:
    import ctypes.util  # here: ctypes would add ~7 ms to every start of the CLI (`--help` too)

    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name or "libc.so.6", use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


def exchange(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Swap two existing paths in one step (Linux ``renameat2(RENAME_EXCHANGE)``); False where
    the system or the file system cannot."""
    fn = _renameat2()
    if fn is None:
        return False
    rc = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    import ctypes

    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), os.fspath(b))


_held = 0  # depth of signals_held() blocks now open
_pending: list[int] = []


def defer_signal(signum: int) -> bool:
    """For a signal handler: True (and the signal remembered) while :func:`signals_held` holds
    signals; the signal is raised again when the outermost block ends. The mask alone does not
    suffice: another thread (torch's, tqdm's) may receive a process signal, and Python then runs
    the handler in the main thread at its next bytecode, inside the held block."""
    if _held:
        if signum not in _pending:
            _pending.append(signum)
        return True
    return False


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Defer SIGINT/SIGTERM/SIGHUP (delivered after the block) so that a swap is never cut in
    two and no handler runs inside native code writing a file (h5py). Nests."""
    global _held
    masked = hasattr(signal, "pthread_sigmask")
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS) if masked else None
    _held += 1
    try:
        yield
    finally:
        _held -= 1
        pending = []
        if not _held:
            pending, _pending[:] = list(_pending), []
        if masked:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)  # a blocked signal arrives here
        if pending:
            signal.raise_signal(pending[0])


def replace_dir(new: str | os.PathLike, out: str | os.PathLike, _swap=exchange) -> None:
    """Put the directory ``new`` at ``out``; an existing ``out`` is replaced atomically and then
    deleted. At every instant ``out`` holds either the old or the new directory."""
    new, out = Path(new), Path(out)
    old: Path | None = None
    with signals_held():
        if not out.exists():
            os.rename(new, out)
            return
        if out.is_dir() and not any(out.iterdir()):
            os.rename(new, out)  # rename(2) replaces an empty directory in one step
            return
        if _swap(new, out):
            old = new  # after the exchange ``new`` names the old directory
        else:
            # fallback: keep the old one aside until the new one is in place; put it back on
            # failure
            old = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.old-")) / "old"
            os.rename(out, old)
            try:
                os.rename(new, out)
            except BaseException:
                os.rename(old, out)
                shutil.rmtree(old.parent, ignore_errors=True)
                raise
            old = old.parent
    shutil.rmtree(old, ignore_errors=True)
