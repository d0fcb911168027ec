"""tracer.memory.small_pages: numpy's huge-page setting is the process's; overlapping holders (the viewport's
BVH worker and the main thread) leave it as they found it."""

import pytest

from tracer import memory


def huge_pages_on(switch) -> bool:
    """numpy's setting, read by setting it and putting it back."""
    setting = switch(True)
    switch(setting)
    return setting


@pytest.mark.parametrize("initial", [True, False])
def test_overlapping_small_pages_restore_numpys_setting_when_the_last_leaves(initial):
    switch = memory._hugepage_switch()
    if switch is None:
        pytest.skip("this numpy has no huge-page switch")
    before = switch(initial)
    try:
        worker, main = memory.small_pages(), memory.small_pages()
        worker.__enter__()
        main.__enter__()
        assert not huge_pages_on(switch)
        worker.__exit__(None, None, None)   # the worker leaves first: the main thread still holds them off
        assert not huge_pages_on(switch)
        main.__exit__(None, None, None)
        assert huge_pages_on(switch) == initial
        with memory.small_pages():
            with memory.small_pages():
                assert not huge_pages_on(switch)
            assert not huge_pages_on(switch)
        assert huge_pages_on(switch) == initial
    finally:
        switch(before)
