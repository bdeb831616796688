import sys

from tubeplan.cli import main

sys.exit(main())
