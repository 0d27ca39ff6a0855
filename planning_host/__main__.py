"""`python -m planning_host`: the planning_host daemon."""

import signal
import sys

# Until the daemon installs its own handlers (after heavy imports such as Open3D, CasADi and
# MuJoCo), SIGINT/SIGTERM end the process at once with exit code 0: nothing is open yet.
signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
signal.signal(signal.SIGINT, lambda *_: sys.exit(0))

from planning_host.daemon import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
