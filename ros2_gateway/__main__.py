"""`python -m ros2_gateway`: the ROS 2 gateway daemon."""

import sys

from ros2_gateway.daemon import main

if __name__ == "__main__":
    sys.exit(main())
