import sys

from sim_robot.cli import main

sys.exit(main())
