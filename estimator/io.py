"""Crash-safe, byte-reproducible file writing.

``write_npz`` writes a NumPy ``.npz`` archive whose bytes depend only on the arrays (fixed zip
timestamps, fixed order), to a temporary file in the target folder that is renamed into place
only once complete: after a crash or Ctrl-C either the old file or the new one exists, never a
half-written one. ``write_json`` does the same for JSON, and ``write_section`` for one section
of a markdown file such as ``RESULTS.md``. A process killed outright (kill -9) leaves its
temporary file, hidden and named ``.<name>.*.tmp`` so that nothing reads it;
``remove_temporaries`` sweeps them.
"""

from __future__ import annotations

import glob
import io
import json
import os
import re
import tempfile
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from estimator.errors import EstimatorError

_EPOCH = (1980, 1, 1, 0, 0, 0)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike, write) -> None:
    """Call ``write(file)`` on a temporary file beside ``path``, then rename it into place."""
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as e:
        raise EstimatorError(f"cannot write {path}: {e.strerror or e}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; look like open()'s files
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def remove_temporaries(path: str | os.PathLike) -> None:
    """Delete the temporary files that killed writers of ``path`` left beside it."""
    path = Path(path)
    for tmp in path.parent.glob(f".{glob.escape(path.name)}.*.tmp"):
        tmp.unlink(missing_ok=True)


def write_npz(
    path: str | os.PathLike, arrays: Mapping[str, np.ndarray], *, compress: bool = False
) -> None:
    """Atomically write ``arrays`` as an .npz with reproducible bytes: uncompressed, or
    deflate-compressed when ``compress``."""
    compression = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED

    def write(f) -> None:
        with zipfile.ZipFile(f, "w") as zf:
            for name, value in arrays.items():
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.asarray(value), allow_pickle=False)
                info = zipfile.ZipInfo(f"{name}.npy", date_time=_EPOCH)
                info.compress_type = compression  # writestr(ZipInfo) ignores the archive default
                info.external_attr = 0o644 << 16
                zf.writestr(info, buf.getvalue())

    atomic_write(Path(path), write)


def write_json(path: str | os.PathLike, obj) -> None:
    """Atomically write ``obj`` as indented JSON."""
    data = (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode()
    atomic_write(Path(path), lambda f: f.write(data))


def write_section(
    path: str | os.PathLike,
    section: str,
    start: str,
    end: str | None = None,
    new_file: str = "# Results\n",
) -> None:
    """Atomically put ``section`` into the markdown file ``path`` in place of its old one.

    The old section begins at the line ``start`` and runs to the line ``end`` (included) or,
    without ``end``, up to the next ``## `` heading; ``section`` itself begins with ``start``
    (and ends with ``end``). With no old section it is appended; a missing file starts as
    ``new_file``. A blank line separates the section from what follows it.
    """
    path = Path(path)
    text = path.read_text() if path.exists() else new_file
    found = re.search(rf"^{re.escape(start)}$", text, re.M)
    if found is None:
        head, rest = (text.rstrip("\n") + "\n\n" if text.strip() else ""), ""
    else:
        head = text[: found.start()]
        if end is None:
            after = re.search(r"^## ", text[found.end() :], re.M)
            stop = len(text) if after is None else found.end() + after.start()
        else:
            after = re.search(rf"^{re.escape(end)}$\n?", text[found.end() :], re.M)
            if after is None:
                raise EstimatorError(f"{path}: {start!r} without {end!r} after it")
            stop = found.end() + after.end()
        rest = text[stop:].lstrip("\n")
    text = head + section.rstrip("\n") + "\n" + ("\n" + rest if rest else "")
    atomic_write(path, lambda f: f.write(text.encode()))


def load_weights_only(path: str | os.PathLike, what: str):
    """``torch.load(path, weights_only=True)`` on the CPU: no code is unpickled; a missing or
    unloadable file is an ``EstimatorError`` naming it as ``what`` (a checkpoint, a policy
    file)."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise EstimatorError(f"{path}: no such {what}")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises many types for bad files
        first = (str(e).splitlines() or [""])[0][:200]
        raise EstimatorError(
            f"{path}: not a loadable {what} ({type(e).__name__}: {first})"
        ) from None


# What reading a damaged or foreign .npz (zip) archive raises: zipfile's NotImplementedError for
# a compression method or zip version it lacks, its RuntimeError for a member flagged as
# encrypted, zlib's error for a corrupt stream, numpy's ValueError for a bad array header.
ARCHIVE_ERRORS = (
    OSError,
    EOFError,
    ValueError,
    NotImplementedError,
    RuntimeError,
    zipfile.BadZipFile,
    zlib.error,
)


def read_npz(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Load an .npz fully, never unpickling; errors name the file."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            magic = f.read(6)
        if magic.startswith(b"\x93NUMPY"):
            raise EstimatorError(f"{path}: a .npy array, not an .npz archive")
        if not magic.startswith(b"PK"):  # np.load would try it as a pickle, and say so
            raise EstimatorError(f"{path}: not an .npz archive (no zip file)")
        z = np.load(path, allow_pickle=False)
        with z:
            return {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise EstimatorError(f"{path}: no such file") from None
    except ARCHIVE_ERRORS as e:
        raise EstimatorError(f"{path}: not a readable .npz archive ({e})") from None


def ensure_writable_dir(path: str | os.PathLike) -> Path:
    """Create ``path`` if needed and check that files can be written in it."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=path, prefix=".write-test-", delete=True)
        probe.close()
    except OSError as e:
        raise EstimatorError(f"cannot write to output folder {path}: {e.strerror or e}") from None
    return path


__all__ = [
    "ARCHIVE_ERRORS",
    "atomic_write",
    "ensure_writable_dir",
    "read_npz",
    "remove_temporaries",
    "write_json",
    "write_npz",
    "write_section",
]
