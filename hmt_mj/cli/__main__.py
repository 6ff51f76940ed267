"""``python -m hmt_mj.cli``: the ``hmt-mj`` command."""

import sys

from hmt_mj.cli.main import main

sys.exit(main())
