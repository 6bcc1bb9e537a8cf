"""``python -m hradviz.cli``: the same as the ``hradviz`` command."""
import sys

from . import main

sys.exit(main())
