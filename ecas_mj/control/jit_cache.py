"""A caching C compiler for CasADi's shell JIT: the MPC's functions are compiled once per machine, not per run.

CasADi's "shell" JIT compiles the generated C source with ``COMPILER FLAGS -c SRC.c -o OBJ.o``; with
``jit_options.compiler`` set to ``python -m ecas_mj.control.jit_cache`` (``compiler_command()``) that call
lands here. The object file is kept under ``cache_dir()`` named by the SHA-256 of the source, the flags
and the compiler's version: the same problem compiles once (about 50 s on a 2-core CPU), and every later
build copies the object file (milliseconds). Concurrent builds of one problem wait for each other on a
lock file; a cache entry is written whole (a temporary file renamed), so a killed compile leaves none.

``ECAS_MJ_CACHE`` moves the cache (default ``~/.cache/ecas_mj``); ``CC`` names the compiler (gcc).
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path


def cache_dir() -> Path:
    root = os.environ.get("ECAS_MJ_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "ecas_mj")
    return Path(root) / "casadi-jit"


def compiler() -> str:
    return os.environ.get("CC") or "gcc"


def compiler_command() -> str:
    """The command CasADi's shell JIT should call as its compiler (this module)."""
    return f"{shlex.quote(sys.executable)} -m ecas_mj.control.jit_cache"


def available() -> bool:
    """Is there a C compiler to JIT with?"""
    return shutil.which(compiler()) is not None


def _version() -> bytes:
    try:
        return subprocess.run([compiler(), "--version"], capture_output=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        return b""


def main(argv: list[str]) -> int:
    sources = [a for a in argv if a.endswith(".c")]
    if len(sources) != 1 or "-o" not in argv or argv.index("-o") + 1 >= len(argv):
        return subprocess.call([compiler(), *argv])  # not a compile this cache knows: pass it on
    src, out = sources[0], argv[argv.index("-o") + 1]
    flags = [a for a in argv if a not in (src, out)]
    digest = hashlib.sha256(Path(src).read_bytes())
    digest.update("\0".join(flags).encode() + b"\0" + _version())
    directory = cache_dir()
    directory.mkdir(parents=True, exist_ok=True)
    entry = directory / f"{digest.hexdigest()}.o"
    if entry.exists():
        shutil.copyfile(entry, out)
        return 0
    with open(directory / f"{entry.stem}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another build of the same source finishes first
        if entry.exists():
            shutil.copyfile(entry, out)
            return 0
        print(f"ecas_mj: compiling the MPC's functions once (a minute or two; cached in {directory})",
              file=sys.stderr, flush=True)
        rc = subprocess.call([compiler(), *argv])
        if rc == 0:
            tmp = directory / f"{entry.stem}.{os.getpid()}.tmp"
            shutil.copyfile(out, tmp)
            os.replace(tmp, entry)
        return rc


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
