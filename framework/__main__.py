"""``python -m framework``. A signal while the command starts (its imports, Hydra's
composition) prints one line and exits 128 + the signal at once (framework.cli.exit_at_once):
the handler is installed before anything heavy is imported."""
import os
import signal
import time

STARTED = time.perf_counter()


def _exit_at_once(signum, frame):  # framework.cli.exit_at_once, before it is importable
    os.write(2, f"interrupted by {signal.Signals(signum).name}\n".encode())
    os._exit(128 + int(signum))


if __name__ == "__main__":
    for _signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_signum, _exit_at_once)
    from framework.cli import main

    main(started=STARTED)
