"""Study 'resonances' of `espijax reproduce`: `python experiments/resonances.py [--out DIR] [--quick]`."""

import sys

from espijax._figures import run_script

if __name__ == "__main__":
    sys.exit(run_script("resonances"))
