"""How busy the machine was with other work while we measured (Linux /proc/stat): a wall-time
comparison of serial and parallel runs means little on a shared machine whose other sessions use
the cores (with autogroup scheduling every session gets an equal share, however many processes it
runs)."""
import os


def _busy_seconds():
    try:
        with open("/proc/stat") as f:
            fields = [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)
    return (sum(fields[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def _own_seconds():
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


class Meter:
    """with Meter() as m: ...  then m.wall, m.own (CPU s of this process and its reaped children),
    m.foreign_cores (average cores used by everything else; None off Linux)."""

    def __enter__(self):
        import time
        self._t, self._b, self._o = time.perf_counter(), _busy_seconds(), _own_seconds()
        return self

    def __exit__(self, *exc):
        import time
        self.wall = time.perf_counter() - self._t
        self.own = _own_seconds() - self._o
        b = _busy_seconds()
        self.foreign_cores = None if b is None or self._b is None else max(0.0, (b - self._b - self.own) / self.wall)
        return False
