"""`app.unraisable`: the expected asynchronous exceptions (the command line's time backstop, a
job's cancel) are kept out of the unraisable hook, and nothing else is."""

from __future__ import annotations

import sys
import weakref
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from app.unraisable import dropping_unraisable


class First(BaseException):
    pass


class Second(BaseException):
    pass


def raise_in_a_weakref_callback(error: BaseException) -> None:
    """Where CPython cannot let an exception travel up: it goes to `sys.unraisablehook`."""
    class Box:
        pass

    def callback(_ref: object) -> None:
        raise error

    box = Box()
    ref = weakref.ref(box, callback)
    del box
    del ref


@contextmanager
def reports() -> Iterator[list[type[BaseException]]]:
    """The kinds of the reports that reach the hook installed before the blocks."""
    seen: list[type[BaseException]] = []

    def hook(report: Any) -> None:
        seen.append(type(report.exc_value))

    saved, sys.unraisablehook = sys.unraisablehook, hook
    try:
        yield seen
    finally:
        sys.unraisablehook = saved


def test_overlapping_blocks_drop_their_kinds_only_and_put_the_hook_back() -> None:
    with reports() as seen:
        before = sys.unraisablehook
        with dropping_unraisable(First):
            with dropping_unraisable(Second):
                raise_in_a_weakref_callback(First())
                raise_in_a_weakref_callback(Second())
                raise_in_a_weakref_callback(ValueError())
            raise_in_a_weakref_callback(Second())  # its block has ended
            raise_in_a_weakref_callback(First())
        raise_in_a_weakref_callback(First())
        assert seen == [ValueError, Second, First]
        assert sys.unraisablehook is before


def test_a_hook_replaced_inside_the_block_is_left_in_place() -> None:
    with reports():
        with dropping_unraisable(First):
            def other(report: Any) -> None:
                pass
            sys.unraisablehook = other
        assert sys.unraisablehook is other

