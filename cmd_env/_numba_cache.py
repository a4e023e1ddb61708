"""Keep numba's on-disk caches of the package's kernels consistent with its sources.

numba invalidates a cached function only when *its own* source file changes, not when a
compiled function it calls from another file does (tested: a caller cached before an edit of its
callee keeps returning the old result). The fused env kernels call kernels in five other
modules, and the model's RK4 calls the generated ``_generated.vdot``, so an edit -- or
``scripts/generate_model.py`` -- could otherwise leave stale machine code in use.

At import (before any kernel is defined) a fingerprint of every ``.py`` file of the package --
and of the project's sibling packages whose kernels call the package's (:data:`SIBLINGS`:
``baselines``' compiled backstepping laws, ``agents``' batched residual base) -- is compared with
the one stored beside the in-tree caches; on a mismatch every cache file of those trees
(``__pycache__/*.nbi``, ``*.nbc``) is deleted and recompiled on first use. Installed,
unmodified packages always match. Caches that numba keeps elsewhere (``NUMBA_CACHE_DIR``, or a
user-wide directory when the package directory is read-only) are not touched: after editing a
kernel there, delete that directory.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
STAMP_NAME = "numba-sources.sha256"


def fingerprint(root: Path = PACKAGE) -> str:
    """SHA-256 over the relative paths and contents of the ``.py`` files under ``root``."""
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode())
        h.update(b"\0")
        h.update(p.read_bytes())
    return h.hexdigest()


#: project packages beside this one whose numba kernels call this package's kernels
SIBLINGS = ("baselines", "agents")


def purge_if_stale(root: Path = PACKAGE, also=None) -> int:
    """Delete the numba cache files under ``root`` and the trees ``also`` if any of their sources
    changed since the stamp (in ``root``) was written, or there is none; returns the number of
    files deleted. ``also`` (default: for the package, its existing :data:`SIBLINGS`; otherwise
    none): trees compiled against ``root``'s kernels, so stale with them."""
    if also is None:
        also = [root.parent / n for n in SIBLINGS if (root.parent / n).is_dir()] if root == PACKAGE else []
    trees = [root, *also]
    stamp = root / "__pycache__" / STAMP_NAME
    fp = fingerprint(root)
    if also:
        h = hashlib.sha256(fp.encode())
        for t in also:
            h.update(t.name.encode() + b"\0" + fingerprint(t).encode())
        fp = h.hexdigest()
    try:
        if stamp.read_text() == fp:
            return 0
    except OSError:
        pass
    removed = 0
    for tree in trees:
        for pattern in ("*.nbi", "*.nbc"):
            for f in tree.rglob(f"__pycache__/{pattern}"):
                try:
                    f.unlink()
                    removed += 1
                except OSError:  # another process removed it, or read-only
                    pass
    try:
        stamp.parent.mkdir(exist_ok=True)
        tmp = stamp.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(fp)
        tmp.replace(stamp)
    except OSError:  # read-only install: numba caches elsewhere (see module docstring)
        pass
    return removed
