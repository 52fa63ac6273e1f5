"""A progress bar on stderr (tqdm, or a plain text bar where tqdm is missing) whose total grows
with each batch: what the campaigns and the reproduction draw while their flights fly."""

from __future__ import annotations

import sys
from dataclasses import dataclass


@dataclass
class _TextBar:
    """The plain text bar's counts, for where tqdm is missing."""

    done: int = 0
    total: int = 0
    what: str = "flights"

    def draw(self) -> None:
        filled = int(30 * self.done / self.total) if self.total else 0
        sys.stderr.write(f"\r{self.what}: [{'#' * filled}{'.' * (30 - filled)}] {self.done}/{self.total} runs")
        sys.stderr.flush()


class Bar:
    """Drawn only when enabled; `grow` adds a batch, `tick` counts one flight."""

    def __init__(self, enabled: bool, what: str = "reproduce"):
        self._bar = None
        self._plain: _TextBar | None = None
        self._tqdm = None  # tqdm's class, the bar made at the first batch: a bar of no total draws "0run"
        if not enabled:
            return
        try:
            from tqdm import tqdm
        except ImportError:
            self._plain = _TextBar(what=what)
        else:
            self._tqdm = tqdm

    def grow(self, n: int, what: str) -> None:
        if self._bar is None and self._tqdm is not None:
            self._bar = self._tqdm(total=n, desc=what, unit="run", file=sys.stderr, dynamic_ncols=True)
        elif self._bar is not None:
            self._bar.total += n
            self._bar.set_description(what)
            self._bar.refresh()
        elif self._plain is not None:
            self._plain.total += n
            self._plain.what = what
            self._plain.draw()

    def tick(self, n: int = 1) -> None:
        if self._bar is not None:
            self._bar.update(n)
        elif self._plain is not None:
            self._plain.done += n
            self._plain.draw()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        elif self._plain is not None:
            sys.stderr.write("\n")
