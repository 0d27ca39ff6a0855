"""`python -m ros2_gateway`: the ROS 2 gateway daemon."""

from ros2_gateway.daemon import main
from runtime.daemon import exit_now

if __name__ == "__main__":
    exit_now(main())
