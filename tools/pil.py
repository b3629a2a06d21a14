"""Processor-in-the-loop on an emulated Cortex-M7 (see docs/pil.md); same as ``cubecorr pil``.

    .venv/bin/python tools/pil.py [--json] [--small-only] [--profile stm32f7]
"""

import sys

from ground.pil import main

if __name__ == "__main__":
    sys.exit(main())
