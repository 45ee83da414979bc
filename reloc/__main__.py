"""``python -m reloc``: the ``reloc`` command line."""

import sys

from reloc.cli import main

sys.exit(main())
