"""Study 'gap' of `espijax reproduce`: `python experiments/gap.py [--out DIR] [--quick]`."""

import sys

from espijax import run_study

if __name__ == "__main__":
    sys.exit(run_study("gap"))
