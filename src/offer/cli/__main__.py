"""``python -m offer.cli``: the ``offer`` command."""

import sys

from offer.cli.main import main

sys.exit(main())
