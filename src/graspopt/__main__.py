"""``python -m graspopt``: the same command line as the ``graspopt`` script."""

import sys

from graspopt.cli import main

sys.exit(main())
