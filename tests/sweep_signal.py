"""Helper of tests/test_sweep_writers.py: `sensorless sweep ARGS...` that signals itself
while a chunk is in flight, after a given number of chunks were stored.

    python sweep_signal.py SIGNAL CHUNKS ARGS...   # e.g. KILL 3 study.toml --out OUT --chunk 2

The command is the installed one (`sensorless.cli.main`, exit status as `python -m
sensorless`); only `run_chunk` is wrapped: once CHUNKS chunks of this process are stored,
the next chunk is computed and then the process sends itself SIGNAL (SIGKILL or SIGINT)
before that chunk is written, so that the signal lands at the same point of the sweep on
any host (an outside poller raced chunks of milliseconds).
"""

from __future__ import annotations

import os
import signal
import sys

from sensorless.cli import main
from sensorless.sweep import run

if __name__ == "__main__":
    sig, after, args = getattr(signal, "SIG" + sys.argv[1]), int(sys.argv[2]), sys.argv[3:]
    # Ctrl-C as a terminal delivers it to a foreground command: Python raises
    # KeyboardInterrupt only if SIGINT was not ignored when it started, and a test suite
    # started in the background by a shell without job control (`pytest ... &` in a
    # script) passes SIGINT ignored to every child; the sweep then ran to the end
    # (exit 0), which is what made this test fail in full-suite runs, never alone
    signal.signal(signal.SIGINT, signal.default_int_handler)
    original, calls = run.run_chunk, [0]

    def run_chunk(scenarios, threads=None):
        batch = original(scenarios, threads)
        calls[0] += 1
        if calls[0] == after + 1:  # `after` chunks stored, this one not yet written
            os.kill(os.getpid(), sig)  # SIGINT: KeyboardInterrupt raised here, at once
        return batch

    run.run_chunk = run_chunk
    sys.exit(main(["sweep", *args]))
