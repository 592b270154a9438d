import sys

from pwl.cli.main import main

sys.exit(main())
