"""``python -m ehss ...`` is the ``ehss`` command."""

import sys

from ehss.cli.main import main

sys.exit(main())
