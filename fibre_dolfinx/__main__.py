"""python3 -m fibre_dolfinx run SCENE.toml"""

import sys

from .cli import main

sys.exit(main())
