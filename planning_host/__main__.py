"""`python -m planning_host`: the planning_host daemon."""

import sys

from planning_host.daemon import main

if __name__ == "__main__":
    sys.exit(main())
