import sys

from cnc_emu.cli import main

sys.exit(main())
