"""Work in a thread of its own beside the bake's thread: the scan conversion, which the bake's thread
watches while it waits (Bake._scan_convert), and a frame of the simulation, which runs while the frame
before it is written (run_beside). No bpy; nothing here touches a cache by itself."""

from __future__ import annotations

import threading
from typing import Any, Callable, Optional

POLL = 0.02  # seconds between two looks at a thread while waiting for it (so Ctrl-C is seen at once)


class InThread:
    """work() run in a thread of its own, its value or its exception handed over by result() once done is
    set."""

    def __init__(self, name: str, work: Callable[[], Any]):
        self.done = threading.Event()
        self._outcome: dict[str, Any] = {}

        def run() -> None:
            try:
                self._outcome["value"] = work()
            except BaseException as error:  # noqa: BLE001  (handed to the waiting thread)
                self._outcome["error"] = error
            finally:
                self.done.set()
        # Not a daemon: an interpreter that exits meanwhile waits for the work (which a cancel shortens).
        threading.Thread(target=run, name=name).start()

    def result(self) -> Any:
        if "error" in self._outcome:
            raise self._outcome["error"]
        return self._outcome["value"]


def run_beside(work: Callable[[], Any], meanwhile: Callable[[], None], interrupter: Optional[Any],
               name: str) -> Any:
    """work() in a thread of its own while meanwhile() runs in this one; then work's value, or its error.

    When meanwhile() fails (a full disk, say) or this thread is interrupted (Ctrl-C), the interrupter is
    canceled so that work stops too, and the error is raised once work has ended: work never outlives
    the call (it may use what the caller frees or unlocks next). Without an interrupter work runs to its
    end first."""
    job = InThread(name, work)
    try:
        meanwhile()
        while not job.done.wait(POLL):
            pass
    except BaseException:
        if interrupter is not None:
            interrupter.cancel()
        job.done.wait()
        raise
    return job.result()
