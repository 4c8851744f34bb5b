"""A busy neighbour: one process that keeps a core busy while a benchmark runs beside it, as
another user's job does on a shared machine (``make bench``'s "beside a busy process" rows).

CartPoleVectorEnv runs on one thread, so a busy process on a 2-core machine leaves it a whole
core; our two numba threads then share the cores with it, and a step waits for whichever thread
the scheduler has set aside. The rows measure that, in the same run as the rest.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys

# The loop checks its parent about every millisecond and ends once it has gone (a SIGKILLed
# bench must not leave a core spinning): after the parent's death getppid names another process.
SPIN = """import os, sys
parent = int(sys.argv[1])
while os.getppid() == parent:
    for _ in range(20_000):
        pass
"""


@contextlib.contextmanager
def busy_neighbour():
    """A process spinning on one core for the duration of the ``with`` block (yields it);
    stopped by its process id when the block ends, however it ends."""
    proc = subprocess.Popen([sys.executable, "-c", SPIN, str(os.getpid())],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        yield proc
    finally:
        proc.kill()
        proc.wait()
