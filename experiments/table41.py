"""Study 'table41' of `espijax reproduce`: `python experiments/table41.py [--out DIR] [--quick]`."""

import sys

from espijax import run_study

if __name__ == "__main__":
    sys.exit(run_study("table41"))
