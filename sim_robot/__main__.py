import sys

from forceplan.sim_robot.cli import main

sys.exit(main())
