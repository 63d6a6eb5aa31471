"""Find a libLLVM that Dr.Jit's LLVM backend can use, before Dr.Jit loads.

Dr.Jit's CPU backend JIT-compiles kernels through libLLVM, which it loads at
run time from ``DRJIT_LIBLLVM_PATH`` (or a default name). On Debian 12 the
default is LLVM 15, which aborts the whole process while compiling a kernel
("LLVM ERROR: Cannot select ... fminimum"); LLVM 14 is refused. LLVM >= 16
works; Debian's ``libllvm19`` is the one measured here.

:func:`configure` is called when :mod:`crystalbox` is imported. It keeps a
usable ``DRJIT_LIBLLVM_PATH`` the user set, otherwise picks the newest
libLLVM >= 16 it can find. It never aborts: when nothing usable is there,
:func:`require` (called where the LLVM backend is first needed) raises
:class:`LLVMNotFound` with the command that installs one.
"""
from __future__ import annotations

import glob
import os
import re
import sys

MIN_VERSION = 16

_SEARCH_GLOBS = (
    "/usr/lib/x86_64-linux-gnu/libLLVM*.so*",
    "/usr/lib/aarch64-linux-gnu/libLLVM*.so*",
    "/usr/lib/llvm-*/lib/libLLVM*.so*",
    "/usr/lib64/libLLVM*.so*",
    "/usr/lib/libLLVM*.so*",
    "/usr/local/lib/libLLVM*.so*",
    "/opt/homebrew/opt/llvm/lib/libLLVM*.dylib",
    "/usr/local/opt/llvm/lib/libLLVM*.dylib",
)

INSTALL_HINT = (
    "Dr.Jit's LLVM backend needs libLLVM >= {min} (LLVM 15, Debian 12's default, "
    "crashes while compiling kernels). Install one, e.g. on Debian/Ubuntu:\n"
    "    sudo apt-get install -y libllvm19\n"
    "or point DRJIT_LIBLLVM_PATH at an existing libLLVM.so of version >= {min}."
)


class LLVMNotFound(RuntimeError):
    """No libLLVM >= 16 was found for Dr.Jit's LLVM backend."""


def llvm_version(path: str) -> int | None:
    """Major LLVM version read from a library file name, or None."""
    name = os.path.basename(path)
    m = re.search(r"libLLVM[-.]?(\d+)", name) or re.search(r"llvm-(\d+)", path)
    if m:
        return int(m.group(1))
    # libLLVM.so.19.1 style
    m = re.search(r"\.so\.(\d+)", name)
    return int(m.group(1)) if m else None


def candidates() -> list[tuple[int, str]]:
    """All libLLVM files found, as (major version, path), newest first."""
    found: dict[str, int] = {}
    for pattern in _SEARCH_GLOBS:
        for path in glob.glob(pattern):
            if not os.path.isfile(path):
                continue
            v = llvm_version(path)
            if v is not None:
                found.setdefault(os.path.realpath(path), v)
    return sorted(((v, p) for p, v in found.items()), reverse=True)


_state: dict[str, str | None] = {"path": None, "problem": None}


def configure() -> str | None:
    """Set ``DRJIT_LIBLLVM_PATH`` to a usable libLLVM if it is not set well.

    Returns the path chosen, or None when none was found (the reason is kept
    for :func:`require`).
    """
    current = os.environ.get("DRJIT_LIBLLVM_PATH")
    if current:
        v = llvm_version(current)
        if os.path.isfile(current) and (v is None or v >= MIN_VERSION):
            _state["path"] = current
            return current
        _state["problem"] = (
            f"DRJIT_LIBLLVM_PATH={current!r} is "
            + ("not a file" if not os.path.isfile(current) else f"LLVM {v}, below {MIN_VERSION}")
        )
    if "drjit" in sys.modules and not current:
        # Too late to influence Dr.Jit; remember it for the error message.
        _state["problem"] = "drjit was imported before crystalbox could set DRJIT_LIBLLVM_PATH"
    for v, path in candidates():
        if v >= MIN_VERSION:
            os.environ["DRJIT_LIBLLVM_PATH"] = path
            _state["path"] = path
            return path
    if _state["problem"] is None:
        found = ", ".join(f"{p} (LLVM {v})" for v, p in candidates()) or "none"
        _state["problem"] = f"no libLLVM >= {MIN_VERSION} found (found: {found})"
    return None


def require() -> str:
    """Return the libLLVM path in use, or raise :class:`LLVMNotFound`."""
    path = _state["path"] or configure()
    if path is None:
        raise LLVMNotFound(f"{_state['problem']}.\n" + INSTALL_HINT.format(min=MIN_VERSION))
    return path
