"""`python -m spacecrawl ...`: the same as the `spacecrawl` command."""

import sys

from spacecrawl.cli import main

sys.exit(main())
