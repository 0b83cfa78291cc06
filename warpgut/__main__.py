import sys

from warpgut.cli import main

sys.exit(main())
