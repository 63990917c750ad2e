"""``python -m rposelib.cli`` (and ``torchrun ... -m rposelib.cli``): the ``rpose`` command."""

from __future__ import annotations

import sys

from rposelib.cli import main

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
