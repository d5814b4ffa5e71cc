import sys

from kiseki.cli import main

sys.exit(main())
