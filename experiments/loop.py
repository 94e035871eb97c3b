"""Study 'loop' of `espijax reproduce`: `python experiments/loop.py [--out DIR] [--quick]`."""

import sys

from espijax import run_study

if __name__ == "__main__":
    sys.exit(run_study("loop"))
