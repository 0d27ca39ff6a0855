"""`python -m perception_host`: the perception_host daemon."""

import sys

from perception_host.daemon import main

if __name__ == "__main__":
    sys.exit(main())
