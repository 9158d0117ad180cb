# Installed by `make venv` as .venv/etc/ipython/ipython_kernel_config.py, which every
# IPython kernel started from .venv (by nbval and by the book build) loads at start-up.
#
# ipykernel 7 logs "Kernel is running over TCP without encryption ..." on every start,
# because nbval and nbclient use local TCP sockets.  The message is written when the
# kernel shuts down, so it lands in the middle of pytest's closing summary line.  We drop
# exactly that record; every other kernel message (and all output of notebook code,
# which reaches the notebook as streams, not through this logger) is untouched.
import logging


class _DropTcpEncryptionNotice(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return "running over TCP without encryption" not in record.getMessage()


logging.getLogger("IPKernelApp").addFilter(_DropTcpEncryptionNotice())
