"""The C kernel (``_kernel.c``), when it was built at install; None otherwise, or when
``MOUSEPOSE_NUMPY=1`` asks for the numpy path (which gives the same results,
tests/test_pose_kernel.py). Callers read ``kernel`` at call time (tests swap it)."""

from __future__ import annotations

import os

try:
    from . import _kernel as kernel
except ImportError:     # pragma: no cover - installed without a C compiler
    kernel = None
if os.environ.get("MOUSEPOSE_NUMPY") == "1":
    kernel = None
