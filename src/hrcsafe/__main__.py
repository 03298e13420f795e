"""``python -m hrcsafe``: the command line (:mod:`hrcsafe.cli`)."""

import sys

from hrcsafe.cli import main

if __name__ == "__main__":
    sys.exit(main())
