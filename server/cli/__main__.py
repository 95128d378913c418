"""``python -m server.cli``: the ``influence`` command."""

import sys

from server.cli import main

sys.exit(main())
