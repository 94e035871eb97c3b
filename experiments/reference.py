"""Study 'reference' of `espijax reproduce`: `python experiments/reference.py [--out DIR] [--quick]`."""

import sys

from espijax._figures import run_script

if __name__ == "__main__":
    sys.exit(run_script("reference"))
