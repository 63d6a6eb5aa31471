"""Where crystalbox finds its bundled data: the package ``crystalbox.data`` (``data/`` in the
repository), shipped as package data, so a wheel installed anywhere finds it too; output folders
written all or nothing, and the digests by which outputs name their input files.

``CRYSTALBOX_DATA`` overrides the location.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path


def data_dir() -> Path:
    env = os.environ.get("CRYSTALBOX_DATA")
    if env:
        return Path(env)
    from . import data

    return Path(data.__file__).resolve().parent


def data_path(*parts: str) -> Path:
    return data_dir().joinpath(*parts)


def sha256_files(*paths) -> str:
    """SHA-256 (hex) of the files' bytes, one after another: how outputs name the inputs (or the
    source code) they were made from."""
    h = hashlib.sha256()
    for path in paths:
        with open(path, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
    return h.hexdigest()


def sha256_file(path) -> str:
    """SHA-256 (hex) of one file's bytes."""
    return sha256_files(path)


@contextmanager
def staged_output_dir(out_dir: Path, *, prefix: str, replace: bool):
    """Write an output folder all or nothing: yield a temporary folder beside ``out_dir``; when the
    block succeeds, move it into place (``replace``: the old folder goes; otherwise its files are
    replaced one by one and the rest kept); when it fails, remove it and leave ``out_dir`` untouched."""
    out_dir = Path(out_dir)
    try:
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=prefix, dir=out_dir.parent))
    except OSError as exc:
        from .errors import UserError

        raise UserError(f"cannot write the output folder ({exc.strerror})",
                        file=str(out_dir)) from None
    try:
        yield tmp
        if out_dir.exists() and not out_dir.is_dir():
            from .errors import UserError

            raise UserError("output exists and is not a directory", file=str(out_dir))
        if out_dir.exists() and replace:
            shutil.rmtree(out_dir)
        if out_dir.exists():
            for p in tmp.iterdir():
                os.replace(p, out_dir / p.name)
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            os.replace(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def check_writable_dir(folder) -> None:
    """Refuse, before any work, a folder that output cannot be written into: a probe file is
    created and removed (permission bits say nothing to root or on a read-only mount)."""
    from .errors import UserError

    folder = Path(folder)
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".crystalbox-probe-"):
            pass
    except OSError as exc:
        raise UserError(f"the output folder is not writable ({exc.strerror})",
                        file=str(folder)) from None


def prepare_output(path, *, force: bool, field: str = "--output") -> Path:
    """Before any work: refuse an output (file or folder) that exists, unless ``force`` (an
    empty folder does not count), and one whose folder cannot be written into."""
    from .errors import UserError

    p = Path(path)
    if p.exists() and not force and not (p.is_dir() and not any(p.iterdir())):
        raise UserError("exists already; nothing was changed (use --force to replace it)",
                        file=str(p), field=field)
    parent = p.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    check_writable_dir(parent)
    return p
