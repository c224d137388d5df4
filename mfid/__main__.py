"""`python -m mfid` is the `mfid` command."""

import sys

from mfid.cli import main

sys.exit(main())
