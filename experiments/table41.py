"""Study 'table41' of `espijax reproduce`: `python experiments/table41.py [--out DIR] [--quick]`."""

import sys

from espijax._figures import run_script

if __name__ == "__main__":
    sys.exit(run_script("table41"))
