import sys

from hmt_mj.cli.main import main

sys.exit(main())
