import sys

from reflexdsl.cli import main

sys.exit(main())
