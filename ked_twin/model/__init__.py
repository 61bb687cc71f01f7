"""The pure core: numpy, scipy and numba kernels; never rclpy.

numba caches a compiled function by its own file only, so a kernel would keep an old copy of
a function it inlines from another file. The cache directory is therefore keyed on a hash of
every source file of this package.
"""

import hashlib
import os
import tempfile
from pathlib import Path

import numba

_sources = sorted(Path(__file__).parent.glob("*.py"))
_digest = hashlib.sha1(b"".join(p.read_bytes() for p in _sources)).hexdigest()[:12]

def _cache_base() -> Path:
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"])
    try:
        return Path.home() / ".cache"
    except RuntimeError:  # no home directory (some CI runners)
        return Path(tempfile.gettempdir())


_base = _cache_base() / "ked_twin"
numba.config.CACHE_DIR = str(_base / f"numba-{_digest}")  # type: ignore[attr-defined]
