"""Writing outputs without losing or clobbering files.

* Every file tractive writes goes through :func:`atomic_write` (or its wrappers
  :func:`write_text`, :func:`write_frame_csv`, :func:`save_figure`): the content goes to a
  temporary file in the same directory, is flushed to disk and then renamed over the
  target, so a kill leaves either the old file or the new one, never half of one. A
  symbolic link at the target is replaced, not followed, so a planted link cannot redirect
  a write. ``exclusive=True`` refuses (atomically) a target that appeared meanwhile.
* A report directory is marked with a ``.tractive-report`` file. tractive writes into an
  empty or new directory, or into one it marked before; it refuses to overwrite files in
  any other directory.
* :func:`output_lock` takes a lock next to an output, so two runs on one output cannot
  mix: the second gets a one-line error. The lock dies with its process.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from pathlib import Path

from ..errors import InputError

MARKER = ".tractive-report"


@contextlib.contextmanager
def atomic_write(path, mode: str = "w", *, exclusive: bool = False, encoding: str | None = "utf-8",
                 newline: str | None = None, suffix: str | None = None):
    """Yield a file handle (or, with ``mode=None``, a temporary path) whose content replaces
    ``path`` atomically when the block ends without an exception."""
    p = Path(path)
    d = p.parent if str(p.parent) else Path(".")
    try:
        sfx = suffix if suffix is not None else (".tmp" if mode is not None else ".tmp" + p.suffix)
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=sfx, dir=d)
    except OSError as exc:
        raise InputError(f"cannot write output: {exc.strerror}", file=str(p)) from None
    ok = False
    try:
        try:
            if mode is None:
                os.close(fd)
                yield Path(tmp)
            else:
                kw = {} if "b" in mode else {"encoding": encoding, "newline": newline}
                with os.fdopen(fd, mode, **kw) as fh:
                    yield fh
                    fh.flush()
                    os.fsync(fh.fileno())
        except OSError as exc:
            if exc.errno not in _FULL:
                raise
            from ..errors import RunError
            raise RunError(f"cannot write output: {exc.strerror}; "
                           f"{'the previous file is kept' if p.exists() else 'nothing was written'}",
                           file=str(p)) from None
        os.chmod(tmp, 0o666 & ~_umask())
        if exclusive:
            try:
                os.link(tmp, p)          # fails if the target exists: no clobbering
            except FileExistsError:
                raise InputError("output file appeared while tractive was writing it; not overwritten",
                                 file=str(p)) from None
            os.unlink(tmp)
        else:
            os.replace(tmp, p)
        ok = True
    finally:
        if not ok:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


_FULL = {errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EROFS, errno.EIO}   # the disk refused the write


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def write_text(path, text: str, *, exclusive: bool = False) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_write(path, "w", exclusive=exclusive, newline="") as fh:
        fh.write(text)


def write_json(path, obj, *, indent=1, exclusive: bool = False) -> None:
    """Write RFC 8259 JSON (NaN/Infinity as null) atomically."""
    from ..validate import dumps_json
    write_text(path, dumps_json(obj, indent=indent) + "\n", exclusive=exclusive)


def write_frame_csv(df, path, *, exclusive: bool = False, **kwargs) -> None:
    """Write a DataFrame as CSV atomically (``kwargs`` go to ``DataFrame.to_csv``)."""
    kwargs.setdefault("index", False)
    with atomic_write(path, "w", exclusive=exclusive, newline="") as fh:
        df.to_csv(fh, **kwargs)


def prepare_report_dir(path: str | Path, filenames: list[str]) -> Path:
    d = Path(path)
    if d.is_symlink():
        raise InputError("report path is a symbolic link; give a real directory", file=str(d))
    if d.exists() and not d.is_dir():
        raise InputError("report path exists and is not a directory", file=str(d))
    if d.exists():
        ours = (d / MARKER).is_file() and not (d / MARKER).is_symlink()
        clash = [f for f in filenames if (d / f).exists() or (d / f).is_symlink()]
        if clash and not ours:
            raise InputError(f"would overwrite {clash[0]} in a directory tractive did not create; "
                             "choose an empty or new --report directory", file=str(d))
    elif not d.parent.exists() and str(d.parent) not in ("", "."):
        pass                                             # created below with its parents
    try:
        d.mkdir(parents=True, exist_ok=True)
        if not (d / MARKER).is_file() or (d / MARKER).is_symlink():
            write_text(d / MARKER, "written by tractive; files here may be replaced by the next report\n")
    except OSError as exc:
        raise InputError(f"cannot create report directory: {exc.strerror}", file=str(d)) from None
    return d


def safe_output_file(path: str | Path, overwrite: bool = False, inputs=()) -> Path:
    """Check an output file before the work (see :func:`tractive.validate.output_file`)."""
    from ..validate import output_file
    return output_file(path, None, overwrite=overwrite, inputs=inputs)


def save_figure(fig, path, axes=()) -> None:
    """Grid the axes, lay out, write a PNG at the house resolution (atomically) and free the figure."""
    import matplotlib.pyplot as plt
    for ax in axes:
        ax.grid(alpha=0.3)
    try:
        fig.tight_layout()
    except Exception:  # noqa: BLE001 - layout is cosmetic; never lose the figure for it
        pass
    p = Path(path)
    try:
        with atomic_write(p, None) as tmp:
            fig.savefig(tmp, dpi=110, format=(p.suffix[1:] or "png"))
    finally:
        plt.close(fig)


class _Lock:
    def __init__(self, path: Path, fh):
        self.path = path
        self.fh = fh

    def release(self) -> None:
        if self.fh is not None:
            with contextlib.suppress(OSError):
                os.unlink(self.path)
            self.fh.close()
            self.fh = None


@contextlib.contextmanager
def output_lock(path):
    """Hold an exclusive lock on ``path`` (through ``PATH.lock``) for the block; a second run
    on the same output gets InputError. The OS drops the lock when the process dies."""
    import fcntl
    p = Path(path)
    lock_path = p.with_name(p.name + ".lock")
    while True:
        try:
            fd = os.open(lock_path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
        except OSError as exc:
            raise InputError(f"cannot create lock file {lock_path.name}: {exc.strerror}", file=str(p)) from None
        fh = os.fdopen(fd, "r+")
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            who = fh.read().strip()
            fh.close()
            raise InputError(f"another tractive run{' (pid ' + who + ')' if who else ''} is writing this output; "
                             "wait for it or choose another --out", file=str(p)) from None
        # the file may have been unlinked by a finishing holder between open and flock
        try:
            same = os.path.samestat(os.fstat(fh.fileno()), os.stat(lock_path))
        except FileNotFoundError:
            same = False
        if same:
            break
        fh.close()
    fh.seek(0)
    fh.truncate()
    fh.write(str(os.getpid()))
    fh.flush()
    lock = _Lock(lock_path, fh)
    try:
        yield lock
    finally:
        lock.release()


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and a rename (no half-written file)."""
    p = Path(path)
    write_text(p, text)
    return p
