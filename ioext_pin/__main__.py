import sys

from ioext_pin.cli import main

sys.exit(main())
