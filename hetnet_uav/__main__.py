import sys

from hetnet_uav.cli.main import main

sys.exit(main())
