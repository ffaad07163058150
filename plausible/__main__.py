"""``python -m plausible COMMAND ...``: the same as the ``plausible`` command."""

import sys

from plausible.cli import console_main

sys.exit(console_main())
