"""A one-line progress bar with the rate and the time left, on stderr."""

import sys
import time

BAR_WIDTH = 30
#: Without a terminal, a line every this fraction of the sweep.
LOG_STEP = 0.1


def _clock(seconds):
    seconds = int(round(seconds))
    hours, rest = divmod(seconds, 3600)
    minutes, seconds = divmod(rest, 60)
    return f'{hours}:{minutes:02d}:{seconds:02d}' if hours else f'{minutes:02d}:{seconds:02d}'


class Progress:
    """Counts finished runs and draws ``[####    ] 120/400 2.9 runs/s ETA 01:36``.

    Args:
        total: Runs of the whole sweep.
        done: Runs finished before this call (a resumed sweep).
        stream: Where to draw (default stderr); a terminal gets one redrawn line,
            anything else a line every 10 % of the sweep.
        enabled: False draws nothing.
    """

    def __init__(self, total, done=0, stream=None, enabled=True):
        self.total, self.done, self.start_done = total, done, done
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.started = time.perf_counter()
        self._tty = hasattr(self.stream, 'isatty') and self.stream.isatty()
        self._logged = -1

    @property
    def elapsed_s(self):
        """float: Wall time since this call started, s."""
        return time.perf_counter() - self.started

    @property
    def runs_per_s(self):
        """float: Runs finished by this call per second of its wall time."""
        elapsed = self.elapsed_s
        return (self.done - self.start_done) / elapsed if elapsed > 0.0 else 0.0

    def text(self):
        """The progress line."""
        fraction = self.done / self.total if self.total else 1.0
        filled = int(round(BAR_WIDTH * fraction))
        rate = self.runs_per_s
        eta = _clock((self.total - self.done) / rate) if rate > 0.0 else '--:--'
        return (f"[{'#' * filled}{' ' * (BAR_WIDTH - filled)}] {self.done}/{self.total} "
                f'{rate:.2f} runs/s ETA {eta}')

    def update(self, count=1):
        """Count ``count`` more finished runs and redraw."""
        self.done += count
        if not self.enabled:
            return
        if self._tty:
            self.stream.write('\r' + self.text())
            self.stream.flush()
            return
        step = int(self.done / max(1, self.total) / LOG_STEP)
        if step != self._logged or self.done == self.total:
            self._logged = step
            self.stream.write(self.text() + '\n')
            self.stream.flush()

    def close(self):
        """End the line on a terminal."""
        if self.enabled and self._tty:
            self.stream.write('\n')
            self.stream.flush()
