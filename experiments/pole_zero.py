"""Study 'pole_zero' of `espijax reproduce`: `python experiments/pole_zero.py [--out DIR] [--quick]`."""

import sys

from espijax._figures import run_script

if __name__ == "__main__":
    sys.exit(run_script("pole_zero"))
