import sys

from possearch.cli import main

sys.exit(main())
