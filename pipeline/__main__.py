# _signal, not signal: the C module is built into the interpreter and its import runs no Python
# code, where the signal module's enum classes take milliseconds in which a Ctrl-C is a traceback
import _signal
import os
import sys


def _while_importing(signum, frame) -> None:
    # Ctrl-C or SIGTERM before the command line is up (importing mujoco, numpy, casadi takes a
    # second or two): nothing has been written yet, so end at once, in one line, without the
    # traceback (or mujoco's "initialization failed") an interrupted import would print
    os.write(2, b"error: interrupted\n" if signum == _signal.SIGINT else b"error: terminated\n")
    os._exit(130 if signum == _signal.SIGINT else 128 + _signal.SIGTERM)


_signal.signal(_signal.SIGINT, _while_importing)
_signal.signal(_signal.SIGTERM, _while_importing)
# the Rerun SDK's Rust logger prints its own ERROR/WARN lines (a full disk: three of them) beside
# the command's one error line, which already says what failed; RUST_LOG set by the user wins
os.environ.setdefault("RUST_LOG", "off")

from pipeline.cli import main  # noqa: E402  (the handlers above must come first)

sys.exit(main())  # main() installs its own handlers for both, inside its try
