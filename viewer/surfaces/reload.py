"""When `viewer show` reloads: the watched files' stamps, polled, settled, compared with
what the last load read. No GL, no threads, no clock of its own: unit-tested alone."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from viewer.files import Stamp, stamp

POLL_S = 0.5  # how often the files are checked for changes while idle
SETTLE_S = 0.15  # a changed file must keep its stamp this long (an editor mid-write)

Stamps = tuple[Stamp, ...]
# What the watch compares: `stamps`' result, or a test's own stand-in (equality is all it uses)
Seen = tuple[object, ...]


def stamps(paths: Sequence[Path]) -> Stamps:
    """Each file's stamp (viewer.files.stamp: a missing file has one too, all -1)."""
    return tuple(stamp(p) for p in paths)


class ReloadWatch:
    """When to reload, from the watched files' stamps; pure: the clock comes in as `now`,
    the stamps from `stamp`.

    The baseline is what the last load read: the stamps its loader took *before* reading
    (`finished(paths, before, now)`). An edit during a load, or right after one, differs
    from that baseline and so always brings another load; a baseline taken when the change
    was seen, or after the load, would hide an edit that landed while the load ran.
    A changed stamp must hold `settle_s` (an editor mid-write) before a load starts.
    """

    def __init__(
        self,
        paths: Sequence[Path],
        now: float,
        stamp: Callable[[list[Path]], Seen] | None = None,
        before: Seen | None = None,
        poll_s: float = POLL_S,
        settle_s: float = SETTLE_S,
    ) -> None:
        self.stamp = stamp or stamps
        self.paths = list(paths)
        self.baseline = before if before is not None else self.stamp(self.paths)
        self.poll_s, self.settle_s = poll_s, settle_s
        self.next_poll = now + poll_s
        self.loading = False  # a load is running
        self.wanted = False  # a change settled while it ran: load again when it ends
        self._changed: Seen | None = None  # stamps seen changed, waiting to settle

    def started(self) -> None:
        self.loading, self.wanted = True, False

    def finished(self, paths: Sequence[Path], before: Seen, now: float) -> bool:
        """A load ended (read or failed); `before`: the stamps of `paths` its loader took
        before reading them. True: load again now (a change settled while it ran)."""
        self.loading = False
        self.paths, self.baseline = list(paths), before
        again = self.wanted and self.stamp(self.paths) != before
        self.wanted = False
        self.next_poll = min(self.next_poll, now)  # look at once: an edit during the load
        return again

    def poll(self, now: float) -> bool:
        """True: start a load now."""
        if now < self.next_poll:
            return False
        self.next_poll = now + self.poll_s
        current = self.stamp(self.paths)
        if current == self.baseline:
            self._changed = None
            return False
        if current != self._changed:  # changed (again): look once more after settle_s
            self._changed = current
            self.next_poll = now + self.settle_s
            return False
        # the same new stamps settle_s apart: the write is done; the baseline is this until
        # the load says what it read
        self.baseline, self._changed = current, None
        if self.loading:
            self.wanted = True
            return False
        return True
