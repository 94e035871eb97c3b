"""Study 'sensitivity' of `espijax reproduce`: `python experiments/sensitivity.py [--out DIR] [--quick]`."""

import sys

from espijax import run_study

if __name__ == "__main__":
    sys.exit(run_study("sensitivity"))
