"""``python -m reloc``: the ``reloc`` command line."""

import sys

from reloc.cli import main

if __name__ == "__main__":
    sys.exit(main())
