import sys

from refbike.cli import main

sys.exit(main())
