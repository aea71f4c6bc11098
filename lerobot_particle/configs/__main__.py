"""``python -m lerobot_particle.configs [NAME]``: a preset's installed path, or the list."""

import sys

from . import main

sys.exit(main())
