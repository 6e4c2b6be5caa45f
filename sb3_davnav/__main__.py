import sys

from sb3_davnav.cli import main

sys.exit(main())
