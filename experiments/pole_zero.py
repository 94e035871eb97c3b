"""Study 'pole_zero' of `espijax reproduce`: `python experiments/pole_zero.py [--out DIR] [--quick]`."""

import sys

from espijax import run_study

if __name__ == "__main__":
    sys.exit(run_study("pole_zero"))
