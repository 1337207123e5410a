"""``python -m hcmpc.cli``: the same as the ``hcmpc`` console script."""

import sys

from hcmpc.cli.main import main

sys.exit(main())
