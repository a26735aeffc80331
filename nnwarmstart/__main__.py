"""``python -m nnwarmstart``: the ``nnws`` command line (also what ``torchrun -m nnwarmstart`` runs)."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
