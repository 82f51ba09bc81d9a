"""Files in and out: size caps on every input, atomic writes, and no output over an input.

Every input is read through :func:`read_bytes` / :func:`read_text` (or checked with
:func:`check_size` when a library reads it), with a cap per kind of file (:data:`SIZE_CAPS`), so
no input can exhaust memory before it is even parsed. Every output is written with
:func:`atomic_write`: readers see the old file or the whole new one. :func:`refuse_overwrite`
stops a command, before any work, from writing over a file it reads (symlinks and hard links
included).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

from reflectorcli.errors import InputError, UsageError

__all__ = ["SIZE_CAPS", "OUTPUT_KINDS", "check_size", "read_bytes", "read_text", "atomic_write", "refuse_overwrite",
           "same_file", "check_output", "check_kind", "check_input_path", "inside"]

_MB = 1 << 20
#: Largest input accepted per kind of file, bytes. Sized far above any real site (the
#: distribution-centre example's map is 3 kB, its layout 1.5 MB, 120 k scans of SCANS.json about
#: 60 MB) and far below this machine's memory once parsed.
SIZE_CAPS: dict[str, int] = {
    "map file": 16 * _MB,
    "mission file": 16 * _MB,
    "layout file": 512 * _MB,
    "scans file": 1024 * _MB,
    "measured positions file": 64 * _MB,
    "CSV log": 1024 * _MB,
    "log": 16 * 1024 * _MB,
    "bag": 16 * 1024 * _MB,
    "DXF drawing": 256 * _MB,
    "file": 64 * _MB,
}


#: The files of a ROS 2 bag folder that hold its messages.
_BAG_FILES = (".db3", ".mcap", ".zstd")


def _cap(what: str) -> int:
    return SIZE_CAPS.get(what, SIZE_CAPS["file"])


def _human(n: int) -> str:
    return f"{n / _MB:,.0f} MB" if n >= _MB else f"{n:,} bytes"


def check_size(path: str | os.PathLike[str], what: str = "file") -> int:
    """Size of ``path`` in bytes; :class:`InputError` when missing, unreadable or over its cap."""
    file = str(path)
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise InputError.single(file, f"{what} not found", hint="check the path") from None
    except OSError as exc:
        raise InputError.single(file, f"cannot read: {exc.strerror}") from None
    if p.is_dir():  # a ROS 2 bag: its message files (other files in the folder are not read)
        size = sum(f.stat().st_size for f in p.iterdir() if f.suffix in _BAG_FILES and f.is_file())
    else:
        size = st.st_size
    cap = _cap(what)
    if size > cap:
        raise InputError.single(file, f"{what} is {_human(size)}, more than the {_human(cap)} reflectorcli reads",
                                hint="is this the right file? split the site into several maps or files")
    return size


def read_bytes(path: str | os.PathLike[str], what: str = "file") -> bytes:
    """The bytes of ``path``, at most its cap (:data:`SIZE_CAPS`); located errors otherwise."""
    file = str(path)
    cap = _cap(what)
    try:
        with open(path, "rb") as fh:
            data = fh.read(cap + 1)
    except FileNotFoundError:
        raise InputError.single(file, f"{what} not found", hint="check the path") from None
    except IsADirectoryError:
        raise InputError.single(file, f"is a directory, not a {what}") from None
    except OSError as exc:
        raise InputError.single(file, f"cannot read: {exc.strerror}") from None
    if len(data) > cap:  # a pipe or a file that grew: never read past the cap
        raise InputError.single(file, f"{what} is more than the {_human(cap)} reflectorcli reads",
                                hint="is this the right file? split the site into several maps or files")
    return data


def read_text(path: str | os.PathLike[str], what: str = "file", *, hint: str | None = None) -> str:
    """UTF-8 text of ``path`` (see :func:`read_bytes`)."""
    data = read_bytes(path, what)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError.single(str(path), f"not UTF-8 text ({exc.reason})", hint=hint) from None


def same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """``a`` and ``b`` are the same file: same resolved path (symlinks followed), or, when both
    exist, the same inode (hard links)."""
    pa, pb = Path(a), Path(b)
    try:
        if pa.resolve() == pb.resolve():
            return True
        return pa.exists() and pb.exists() and os.path.samefile(pa, pb)
    except (OSError, RuntimeError):  # RuntimeError: a symlink loop (check_output reports it)
        return False


def inside(path: str | os.PathLike[str], folder: str | os.PathLike[str]) -> bool:
    """``path`` resolves to a file inside the directory ``folder`` (at any depth, symlinks followed)."""
    try:
        p, f = Path(path).resolve(), Path(folder).resolve()
    except (OSError, RuntimeError):
        return False
    return p != f and f in p.parents


def refuse_overwrite(outputs: Iterable[tuple[str, str | os.PathLike[str] | None]],
                     inputs: Iterable[str | os.PathLike[str] | None]) -> None:
    """:class:`UsageError` (exit 2) when an output ``(what, path)`` is one of the ``inputs``, or
    a file inside an input folder (a ROS 2 bag, a survey folder)."""
    ins = [Path(p) for p in inputs if p is not None]
    for what, out in outputs:
        if out is None:
            continue
        for src in ins:
            if same_file(out, src):
                raise UsageError(f"{what} '{out}' is the input file '{src}': writing it would destroy it",
                                 hint="give the output another name")
            # a ROS 2 bag given as the folder or as one of its message files: nothing may go inside it
            folder = src.parent if src.suffix in _BAG_FILES and _is_bag_folder(src.parent) else src
            if _is_bag_folder(folder) and inside(out, folder):
                raise UsageError(f"{what} '{out}' is inside the input folder '{folder}': writing it would change "
                                 "that input", hint="write the output outside the folder")


def _is_bag_folder(p: Path) -> bool:
    """A folder an input reads as a whole (a ROS 2 bag): no output may go inside it. Other
    folders given as inputs are refused by the command that reads them."""
    try:
        return p.is_dir() and ((p / "metadata.yaml").exists() or any(f.suffix in _BAG_FILES for f in p.iterdir()))
    except OSError:
        return False


#: The longest file name (one path component) and path the tool writes: the usual Linux and
#: macOS limits (NAME_MAX, PATH_MAX), so an over-long name is a located error before any work.
NAME_MAX, PATH_MAX = 255, 4096


def _is_text(head: bytes) -> bool:
    if b"\0" in head:
        return False
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as exc:  # a multi-byte character cut at the end of the head is fine
        return exc.start >= len(head) - 3
    return True


def _yaml_with(*keys: bytes) -> Callable[[bytes], bool]:
    def sniff(head: bytes) -> bool:
        lines = head.splitlines()
        return _is_text(head) and any(line.startswith(k) for line in lines for k in keys)
    return sniff


def _csv(head: bytes) -> bool:
    first = head.split(b"\n", 1)[0]
    return _is_text(head) and b"," in first


#: What an existing file must look like (its first 64 kB) to be replaced by an output of that
#: kind: an output never replaces a file of another kind (a map, a drawing, a bag, notes).
#: Empty files may always be replaced.
OUTPUT_KINDS: dict[str, Callable[[bytes], bool]] = {
    "layout": lambda h: _is_text(h) and b"kind: reflectorcli/layout" in h,
    "map": _yaml_with(b"roads:", b"grid:", b"name:"),
    "mission": _yaml_with(b"map:", b"name:"),
    "csv": _csv,
    "svg": lambda h: _is_text(h) and (b"<svg" in h or h.lstrip().startswith(b"<?xml")),
    "png": lambda h: h.startswith(b"\x89PNG\r\n\x1a\n"),
    "pdf": lambda h: h.startswith(b"%PDF"),
    "html": lambda h: _is_text(h) and h.lstrip()[:15].lower().startswith((b"<!doctype html", b"<html")),
    "dxf": lambda h: _is_text(h) and h.lstrip().startswith(b"0") and b"SECTION" in h[:64],
    "text": _is_text,
    "json": lambda h: _is_text(h) and h.lstrip()[:1] in (b"{", b"["),
    "ros1 bag": lambda h: h.startswith(b"#ROSBAG V2.0"),
}


def _check_name(path: Path, what: str) -> None:
    text = os.fspath(path)
    long = next((part for part in path.parts if len(os.fsencode(part)) > NAME_MAX), None)
    if long is not None:
        raise UsageError(f"{what} '{text[:60]}...': a name in the path is {len(os.fsencode(long)):,} bytes long, "
                         f"more than the {NAME_MAX} a file system allows", hint="give a shorter name")
    if len(os.fsencode(text)) > PATH_MAX:
        raise UsageError(f"{what} '{text[:60]}...': the path is {len(os.fsencode(text)):,} bytes long, "
                         f"more than the {PATH_MAX:,} a file system allows", hint="give a shorter path")


def check_input_path(path: str | os.PathLike[str], what: str = "input") -> None:
    """:class:`UsageError` for an input path that no file system can open: over-long names and
    symlink loops (before the command reads anything)."""
    p = Path(path)
    _check_name(p, what)
    try:
        p.resolve()
    except RuntimeError:
        raise UsageError(f"{what} '{p}' is a symbolic link loop", hint="check the link with `ls -l`") from None


def check_kind(path: str | os.PathLike[str], what: str, kind: str) -> None:
    """:class:`UsageError` when ``path`` is an existing, non-empty file that is not of ``kind``
    (:data:`OUTPUT_KINDS`): an output replaces only a file of the kind it writes."""
    p = Path(path)
    if kind not in OUTPUT_KINDS or not p.is_file():
        return
    try:
        with open(p, "rb") as fh:
            head = fh.read(65536)
    except OSError as exc:
        raise UsageError(f"cannot write {what} '{p}': {exc.strerror}") from None
    if head and not OUTPUT_KINDS[kind](head):
        raise UsageError(f"{what} '{p}' exists and is not a {kind} file; not replacing it",
                         hint=f"give a new name (an existing {kind} file is replaced)")


def check_output(path: str | os.PathLike[str], what: str = "output", kind: str | None = None, *,
                 folder: bool = False) -> None:
    """The output rule, applied before any work: :class:`UsageError` (exit 2) when ``path``
    cannot be written as ``what``.

    - an over-long name or path, a symbolic link loop;
    - a directory where a file goes (``folder=False``) or a file where a folder goes;
    - a missing parent folder that cannot be made: the nearest existing ancestor is not a
      writable directory (missing folders are created by the write, for every output alike);
    - an existing file that is not of ``kind`` (:data:`OUTPUT_KINDS`; empty files excepted).
    """
    p = Path(path)
    _check_name(p, what)
    try:
        p.resolve()
    except RuntimeError:
        raise UsageError(f"{what} '{p}' is a symbolic link loop", hint="remove the link or give another name") from None
    if p.is_symlink() and not p.exists():
        raise UsageError(f"{what} '{p}' is a symbolic link to nowhere", hint="remove the link or give another name")
    if p.exists():
        if p.is_dir() and not folder:
            raise UsageError(f"{what} '{p}' is a directory", hint="give a file name")
        if not p.is_dir() and folder:
            raise UsageError(f"{what} '{p}' is a file, not a folder", hint="give a new or existing folder")
        if not os.access(p, os.W_OK):
            raise UsageError(f"cannot write {what} '{p}': permission denied")
        if kind is not None:
            check_kind(p, what, kind)
    probe = p.parent if str(p.parent) else Path(".")
    while not probe.exists() and not probe.is_symlink() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise UsageError(f"cannot write {what} '{p}': '{probe}' is a file, not a folder",
                         hint="give a path whose folders are folders")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise UsageError(f"cannot write {what} '{p}': folder '{probe}' is not writable")


def atomic_write(path: str | os.PathLike[str], content: str | bytes) -> None:
    """Write ``content`` to ``path`` so that readers see the old file or the whole new one.

    The data goes to a temporary file in the same directory, is flushed to disk, then renamed
    over the target; on any failure the temporary file is removed and the target is untouched.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    data = content.encode("utf-8") if isinstance(content, str) else content
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        # mkstemp makes the file private (0600); give it the mode a plain open() would
        os.fchmod(fd, _file_mode(target))
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _file_mode(target: Path) -> int:
    """The existing file's mode, else 0666 less the process umask."""
    try:
        return target.stat().st_mode & 0o777
    except OSError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask
