"""The ``choreo`` logger's warnings, caught where a caller shows them (the studio, the cache)."""
from __future__ import annotations

import logging
import threading
from contextlib import contextmanager
from typing import Iterator

log = logging.getLogger("choreo")


@contextmanager
def logged_warnings() -> Iterator[list[str]]:
    """The messages of warnings the ``choreo`` logger gets from this thread while the block runs."""
    caught: list[str] = []
    me = threading.get_ident()

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            if record.thread == me and record.levelno >= logging.WARNING:
                caught.append(record.getMessage())
    handler = Keep()
    log.addHandler(handler)
    try:
        yield caught
    finally:
        log.removeHandler(handler)
