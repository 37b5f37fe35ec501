"""``python -m towcable ...`` is ``towcable ...``."""
import sys

from towcable.cli import main

sys.exit(main())
