"""The memory check's message says where its limit comes from.  With ``$DTVIEWER_MEMORY_LIMIT``
set it said "0.1 GiB is free ... (set DTVIEWER_MEMORY_LIMIT to override the check)", as if the
machine were short of memory and the variable not set already; now it names the limit as set and
the fix (raise it, or unset it).  Without the variable the message is the machine's, as before."""

from __future__ import annotations

import pytest

from dtviewer.core import memory
from dtviewer.core.memory import GiB, MemoryBudgetError, check_memory


@pytest.mark.parametrize("env, allows", [("100M", "100 MiB"), ("1M", "1 MiB"), ("2k", "2 KiB"),
                                         ("0.2G", "0.2 GiB"), ("300000000", "0.3 GiB")])
def test_a_limit_from_the_variable_is_named_with_the_fix(monkeypatch, env, allows):
    monkeypatch.setenv("DTVIEWER_MEMORY_LIMIT", env)
    need = int(0.3 * GiB) + 12345
    with pytest.raises(MemoryBudgetError) as err:
        check_memory(need, "the transfer onto the target (8,431 vertices, 16,843 triangles)")
    assert str(err.value) == (
        "the transfer onto the target (8,431 vertices, 16,843 triangles) needs about 0.3 GiB of memory but "
        f"the limit DTVIEWER_MEMORY_LIMIT={env} allows {allows}; raise it (e.g. DTVIEWER_MEMORY_LIMIT=308M) "
        "or unset it to compare against the memory the machine has free.")
    monkeypatch.setenv("DTVIEWER_MEMORY_LIMIT", "308M")            # the suggested limit is enough
    check_memory(need, "the transfer")


def test_without_the_variable_the_machine_s_free_memory_is_said(monkeypatch):
    monkeypatch.delenv("DTVIEWER_MEMORY_LIMIT", raising=False)
    monkeypatch.setattr(memory, "available_bytes", lambda: int(0.5 * GiB))
    with pytest.raises(MemoryBudgetError) as err:
        check_memory(int(2.25 * GiB), "the correspondence")
    assert str(err.value) == (
        "the correspondence needs about 2.2 GiB of memory but 0.5 GiB is free; close other programs, use a "
        "machine with more memory or a decimated mesh (set DTVIEWER_MEMORY_LIMIT to override the check).")
