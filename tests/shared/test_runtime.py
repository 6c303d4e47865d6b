"""intphys.shared.runtime: the allocator setting is applied once and reports whether it took."""

from __future__ import annotations

import platform

import pytest

from intphys.shared import runtime


def test_keep_freed_memory_is_idempotent():
    first = runtime.keep_freed_memory()
    assert runtime.keep_freed_memory() is first


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only")
def test_keep_freed_memory_takes_on_glibc():
    assert runtime.keep_freed_memory() is True
