import sys

from linefollow.cli.app import main

sys.exit(main())
