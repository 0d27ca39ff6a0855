"""`python -m robot_host`: the robot_host daemon."""

import sys

from robot_host.daemon import main

if __name__ == "__main__":
    sys.exit(main())
