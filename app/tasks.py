"""Long work off the GUI thread: a function run in the thread pool, reporting back by signals."""
from __future__ import annotations

import sys
import traceback
from typing import Callable

from PySide6.QtCore import QObject, QRunnable, QThreadPool, Signal

from core.errors import ChoreoError


class TaskSignals(QObject):
    done = Signal(object)
    failed = Signal(str)
    progress = Signal(float, str)


class Task(QRunnable):
    """Runs ``fn(progress)``; ``progress(fraction, message)`` may be called from the worker."""

    def __init__(self, fn: Callable) -> None:
        super().__init__()
        self.fn = fn
        self.signals = TaskSignals()
        self.setAutoDelete(False)

    def run(self) -> None:
        try:
            result = self.fn(lambda f, m="": self.signals.progress.emit(float(f), str(m)))
        except ChoreoError as exc:
            self.signals.failed.emit(str(exc))
        except Exception as exc:  # the window must never die of a bug in a worker: log it, say it
            traceback.print_exc(file=sys.stderr)
            self.signals.failed.emit(f"unexpected error: {exc}")
        else:
            self.signals.done.emit(result)


_running: set[Task] = set()


def run_task(fn: Callable, done: Callable, failed: Callable, progress: Callable | None = None) -> Task:
    task = Task(fn)
    _running.add(task)
    task.signals.done.connect(done)
    task.signals.failed.connect(failed)
    if progress is not None:
        task.signals.progress.connect(progress)
    task.signals.done.connect(lambda *_: _running.discard(task))
    task.signals.failed.connect(lambda *_: _running.discard(task))
    QThreadPool.globalInstance().start(task)
    return task
