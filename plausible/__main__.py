"""``python -m plausible COMMAND ...``: the same as the ``plausible`` command."""

import sys

from plausible.cli import main

sys.exit(main())
