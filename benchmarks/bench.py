"""The benchmark as a script: same as `viewer bench` (see viewer/bench.py for what it measures).

usage: python benchmarks/bench.py [--cells 1280,81920,1310720] [--sizes 800x600,1920x1080] ...
"""

import sys

from viewer.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
