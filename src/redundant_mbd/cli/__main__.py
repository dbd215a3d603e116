"""``python -m redundant_mbd.cli``: the ``redundant-mbd`` command."""

import sys

from .main import main

sys.exit(main())
