"""`python -m perception_host`: the perception_host daemon."""

import os
import signal

# Until the daemon installs its own handlers (after heavy imports such as Open3D, CasADi and
# MuJoCo), SIGINT/SIGTERM end the process at once with exit code 0: nothing is open yet, and an
# interpreter teardown in the middle of an import has nothing to do but can take seconds.
signal.signal(signal.SIGTERM, lambda *_: os._exit(0))
signal.signal(signal.SIGINT, lambda *_: os._exit(0))

from perception_host.daemon import main  # noqa: E402
from runtime.daemon import exit_now  # noqa: E402

if __name__ == "__main__":
    exit_now(main())
