import sys

from quadftc.cli.main import main

sys.exit(main())
