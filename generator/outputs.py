"""Writing a user's outputs safely.

Rules every command that writes follows:

* ykgen only ever replaces what it wrote itself. An output directory carries a manifest
  (``.ykgen-manifest``: what wrote it and the sha256 of every file); a directory that is
  neither new, empty, nor an unchanged earlier output of the same command is refused, and so
  is a single output file that is not an earlier ykgen output of the same kind.
* The target never disappears and is never half-written: the new tree is written beside it
  and swapped in with one ``renameat2(RENAME_EXCHANGE)`` where the kernel has it, otherwise
  with two renames rolled back on failure; interrupts are held off during the swap.
* Temporary files are removed whatever fails or interrupts (SIGTERM is turned into an
  exception by the command line, so that cleanup runs); written files get the user's umask.
"""
import contextlib
import ctypes
import errno
import hashlib
import json
import os
import shutil
import signal
import stat
import sys
import tempfile
from pathlib import Path

from .errors import YkgenError

# JSON inside, but no .json suffix: the firmware examples' build files glob NAME.json
MANIFEST = ".ykgen-manifest"
_TMP_TAG = ".ykgen-"


def umask():
    m = os.umask(0)
    os.umask(m)
    return m


def _sha(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 16), b""):
            h.update(block)
    return h.hexdigest()


def _names(items, n=3):
    items = sorted(items)
    more = f" and {len(items) - n} more" if len(items) > n else ""
    return ", ".join(items[:n]) + more


def _guard_location(out, what):
    """Refuse a directory whose replacement would pull the ground from under the user: the
    file-system root, the current directory or any directory above it."""
    real = out.resolve()
    if real.parent == real:
        raise YkgenError(f"cannot write {what} to '{out}': it is the root of the file system; "
                         "give a new directory")
    cwd = Path.cwd().resolve()
    if cwd == real or real in cwd.parents:
        raise YkgenError(f"cannot write {what} to '{out}': it is the current directory or holds it; "
                         "give a new directory, e.g. -o out/NAME")
    return real


def check_dir(out, kind, what):
    """Fail (before any work) unless ``out`` may be replaced by an output of ``kind``."""
    out = Path(out)
    if out.is_symlink() and not out.exists():
        raise YkgenError(f"cannot write {what} to '{out}': it is a dangling symbolic link")
    real = _guard_location(out, what)
    if not real.exists():
        return real
    if not real.is_dir():
        raise YkgenError(f"cannot write {what} to '{out}': it exists and is not a directory")
    try:
        entries = {p.name for p in real.iterdir()}
    except OSError as e:
        raise YkgenError(f"cannot write {what} to '{out}': cannot list it ({e.strerror})") from None
    if not entries:
        return real
    if MANIFEST not in entries:
        raise YkgenError(f"cannot write {what} to '{out}': it holds files ykgen did not write "
                         f"({_names(entries)}); give a new or empty directory")
    try:
        man = json.loads((real / MANIFEST).read_text())
        files = man["files"]
        if not isinstance(files, dict):
            raise TypeError
    except (OSError, ValueError, KeyError, TypeError):
        raise YkgenError(f"cannot write {what} to '{out}': its {MANIFEST} is unreadable; "
                         "give a new or empty directory") from None
    if man.get("kind") != kind:
        raise YkgenError(f"cannot write {what} to '{out}': it holds the output of 'ykgen "
                         f"{man.get('kind')}', not of 'ykgen {kind}'; give another directory")
    extra = {p.relative_to(real).as_posix() for p in real.rglob("*") if not p.is_dir()} - set(files) - {MANIFEST}
    extra |= {p.relative_to(real).as_posix() + "/" for p in real.rglob("*")
              if p.is_dir() and not any(f.startswith(p.relative_to(real).as_posix() + "/") for f in files)}
    if extra:
        raise YkgenError(f"cannot write {what} to '{out}': it holds files ykgen did not write "
                         f"({_names(extra)}); move them out, or give another directory")
    changed = [f for f, h in files.items() if not (real / f).is_file() or _sha(real / f) != h]
    if changed:
        raise YkgenError(f"cannot write {what} to '{out}': changed since ykgen wrote it: {_names(changed)}; "
                         "move the changed files out, or give another directory")
    return real


@contextlib.contextmanager
def _signals_held():
    """Hold SIGINT and SIGTERM off for the few system calls of a swap."""
    held = {signal.SIGINT, signal.SIGTERM}
    if hasattr(signal, "pthread_sigmask"):
        old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
    else:  # pragma: no cover - not POSIX
        yield


_renameat2 = None


def _exchange(a, b):
    """Swap two directory entries in one step (Linux renameat2 RENAME_EXCHANGE). Returns
    False where the kernel or file system cannot, so that the caller falls back."""
    global _renameat2
    if not sys.platform.startswith("linux"):
        return False
    if _renameat2 is None:
        try:
            f = ctypes.CDLL(None, use_errno=True).renameat2
        except (AttributeError, OSError):
            _renameat2 = False
            return False
        f.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
        f.restype = ctypes.c_int
        _renameat2 = f
    if _renameat2 is False:
        return False
    AT_FDCWD, RENAME_EXCHANGE = -100, 2
    if _renameat2(AT_FDCWD, os.fsencode(a), AT_FDCWD, os.fsencode(b), RENAME_EXCHANGE) == 0:
        return True
    e = ctypes.get_errno()
    if e in (errno.EINVAL, errno.ENOSYS, errno.EPERM, errno.ENOTSUP):
        return False
    raise OSError(e, os.strerror(e), str(b))


def _between_renames():
    """The point between the two renames of the fallback swap (tests inject a fault here)."""


def swap_in(tmp, out):
    """Put the complete directory ``tmp`` at ``out``; an old ``out`` ends up removed. ``out``
    exists, whole, at every instant: the old one until the swap, the new one after it."""
    with _signals_held():
        if not out.exists():
            os.rename(tmp, out)
            return
        if _exchange(tmp, out):
            shutil.rmtree(tmp, ignore_errors=True)  # now holds the old output
            return
        old = Path(f"{tmp}.old")
        os.rename(out, old)
        try:
            _between_renames()
            os.rename(tmp, out)
        except BaseException:
            os.rename(old, out)
            raise
        shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def staged_dir(out, kind, what, meta=None):
    """Yield a fresh directory beside ``out`` to write into; on success it replaces ``out``
    (checked again just before the swap) with a manifest of what is in it. On any failure or
    interrupt the staged directory is removed and ``out`` is untouched."""
    real = check_dir(out, kind, what)
    parent = real.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)  # like mkdir -p: -o build/gen/strut just works
    except OSError as e:
        raise YkgenError(f"cannot write {what} to '{out}': cannot create '{parent}' ({e.strerror})") from None
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{real.name}{_TMP_TAG}", dir=parent))
    except OSError as e:
        raise YkgenError(f"cannot write {what} to '{out}': {e.strerror}") from None
    try:
        mode = stat.S_IMODE(real.stat().st_mode) if real.is_dir() else 0o777 & ~umask()
        os.chmod(tmp, mode)
        yield tmp
        files = {p.relative_to(tmp).as_posix(): _sha(p) for p in sorted(tmp.rglob("*")) if p.is_file()}
        from . import __version__
        (tmp / MANIFEST).write_text(json.dumps({"ykgen": __version__, "kind": kind, **(meta or {}),
                                                "files": files}, indent=1, sort_keys=True) + "\n")
        check_dir(out, kind, what)  # nothing changed there while we worked
        swap_in(tmp, real)
    except OSError as e:
        raise YkgenError(f"cannot write {what} to '{out}': {e.strerror or e}") from None
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def check_file(path, kind, what="the JSON report"):
    """Fail (before any work) unless ``path`` is new or an earlier ykgen output of ``kind``."""
    if path is None:
        return None
    p = Path(path)
    real = p.resolve()
    d = real.parent
    if not d.is_dir():
        raise YkgenError(f"cannot write '{path}': the directory '{p.parent}' does not exist")
    if real.is_dir():
        raise YkgenError(f"cannot write '{path}': it is a directory")
    if real.exists():
        try:
            doc = json.loads(real.read_text())
        except (OSError, ValueError):
            doc = None
        if not (isinstance(doc, dict) and "ykgen" in doc and doc.get("output") == kind):
            raise YkgenError(f"cannot write '{path}': it exists and is not {what} of an earlier "
                             f"'ykgen {kind} --json'; give a new file name")
    return real


def check_new_or_own(out, ours=None, who=None):
    """Fail before any work unless ``out`` is a new file in an existing directory, or (when
    ``ours`` is given) a file ``ours(path)`` recognizes as one ``who`` wrote."""
    p = Path(out)
    if not p.parent.resolve().is_dir():
        raise YkgenError(f"cannot write '{out}': the directory '{p.parent}' does not exist")
    if p.is_dir():
        raise YkgenError(f"cannot write '{out}': it is a directory")
    if p.exists() and not (ours is not None and ours(p)):
        why = f"was not written by {who}" if ours is not None else "is not ykgen's to replace"
        raise YkgenError(f"cannot write '{out}': it exists and {why}; give a new file name")


def write_file(path, text, kind, what="the JSON report"):
    """Write ``text`` to ``path`` atomically (a temporary file beside it, then a rename), after
    the same check as :func:`check_file`."""
    atomic_write(check_file(path, kind, what), text, path)


def atomic_write(real, text, shown=None):
    """Write ``text`` to the resolved path ``real`` through a temporary file beside it and a
    rename: the file is whole or untouched. Errors name ``shown`` (the path as the user gave it)."""
    shown = real if shown is None else shown
    try:
        fd, tmp = tempfile.mkstemp(dir=real.parent, prefix=f".{real.name}{_TMP_TAG}", suffix=".tmp")
    except OSError as e:
        raise YkgenError(f"cannot write '{shown}': {e.strerror}") from None
    try:
        with os.fdopen(fd, "wb" if isinstance(text, bytes) else "w") as f:
            f.write(text)
        os.chmod(tmp, 0o666 & ~umask())
        with _signals_held():
            os.replace(tmp, real)
    except OSError as e:
        raise YkgenError(f"cannot write '{shown}': {e.strerror}") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
