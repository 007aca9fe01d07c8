import sys

from physaug.cli import main

sys.exit(main())
