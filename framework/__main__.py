"""``python -m framework``. A signal while the command starts (its imports, Hydra's
composition) prints one line and exits 128 + the signal at once (framework.cli.exit_at_once):
the handler is installed before anything heavy is imported. Once the command is done (its
run closed, every file written, the atexit handlers run) the process ends without the
interpreter's teardown of its modules (1.6 s of CPU after the cached smoke experiment)."""
import atexit
import os
import signal
import sys
import time

STARTED = time.perf_counter()
#: the command's exit status once it is known (None: an uncaught error, a normal exit)
_status = None


def _exit_at_once(signum, frame):  # framework.cli.exit_at_once, before it is importable
    os.write(2, f"interrupted by {signal.Signals(signum).name}\n".encode())
    os._exit(128 + int(signum))


def _end_now() -> None:
    """The last atexit handler (registered first): with the status known, flush and end."""
    if _status is None:
        return
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # a closed or broken pipe: nothing more can be written
            pass
    os._exit(_status)


if __name__ == "__main__":
    for _signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_signum, _exit_at_once)
    atexit.register(_end_now)
    from framework.cli import main

    try:
        main(started=STARTED)
        _status = 0
    except SystemExit as exc:
        if exc.code is None or isinstance(exc.code, int):
            _status = exc.code or 0
        raise
