"""The uncertainty benchmark (issue: do the paper's claims hold?). Thin wrapper over reloc.benchmark.

    python examples/uncertainty_benchmark.py --backbones random pretrained   # the full comparison (docs/benchmark.md)
    python examples/uncertainty_benchmark.py --quick    # one seed, one family (CI)

Also: ``reloc benchmark [--quick]``. Writes results.json, tables.md and numbing.png to --out.
"""

import sys

from reloc.cli import main

if __name__ == "__main__":
    sys.exit(main(["-v", "benchmark", *sys.argv[1:]]))
