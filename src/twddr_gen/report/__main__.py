"""``python -m twddr_gen.report``."""

import sys

from . import main

if __name__ == "__main__":
    sys.exit(main())
