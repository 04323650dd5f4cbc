"""Build wbik objects on its compiled kernel or on its Python path, for benchmarks of both."""

from __future__ import annotations

import contextlib
import os


@contextlib.contextmanager
def kernel_switch(compiled: bool):
    """wbik objects built inside take the compiled kernel or the Python path (WBIK_KERNEL)."""
    old = os.environ.get("WBIK_KERNEL")
    os.environ["WBIK_KERNEL"] = "1" if compiled else "0"
    try:
        yield
    finally:
        if old is None:
            del os.environ["WBIK_KERNEL"]
        else:
            os.environ["WBIK_KERNEL"] = old
