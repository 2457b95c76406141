"""What sandboxed policies print: drained as it comes, kept per episode up to a cap.

The policy's stdout and stderr never reach the command line's own output; the runner writes
each episode's text to the run folder's policy log instead.
"""

from __future__ import annotations

import os
import select
import threading
from typing import IO


class OutputCapture:
    """Drains a pipe in a thread (so a chatty policy never blocks on a full pipe), keeping the
    first ``cap`` bytes of each episode and counting the rest."""

    def __init__(self, pipe: IO[bytes], cap: int) -> None:
        self.fd = pipe.fileno()
        self._pipe = pipe
        os.set_blocking(self.fd, False)
        self.cap = cap
        self._kept = bytearray()
        self._dropped = 0
        self._lock = threading.Lock()
        self._open = True
        self._thread = threading.Thread(target=self._drain_forever, daemon=True)
        self._thread.start()

    def _read_available(self) -> bool:
        """Read what the pipe holds now (caller holds the lock); False at end of file."""
        while True:
            try:
                chunk = os.read(self.fd, 1 << 16)
            except BlockingIOError:
                return True
            except OSError:
                return False
            if not chunk:
                return False
            room = max(0, self.cap - len(self._kept))
            self._kept += chunk[:room]
            self._dropped += len(chunk) - min(room, len(chunk))

    def _drain_forever(self) -> None:
        while self._open:
            try:
                ready, _, _ = select.select([self.fd], [], [], 0.2)
            except (OSError, ValueError):
                return
            if ready:
                with self._lock:
                    if not self._open or not self._read_available():
                        return

    def take(self) -> str:
        """Everything printed since the last call (the pipe drained first, unless the sandbox
        is gone and :meth:`close` drained it), as text."""
        with self._lock:
            if self._open:
                self._read_available()
            text = self._kept.decode("utf-8", errors="replace")
            if self._dropped:
                text += f"\n[... {self._dropped} more bytes not kept: output is capped at "
                text += f"{self.cap} bytes per episode]\n"
            self._kept, self._dropped = bytearray(), 0
        return text

    def close(self) -> None:
        with self._lock:
            if self._open:
                self._read_available()
            self._open = False
        self._pipe.close()
