"""Study 'noise_disturbance' of `espijax reproduce`: `python experiments/noise_disturbance.py [--out DIR] [--quick]`."""

import sys

from espijax._figures import run_script

if __name__ == "__main__":
    sys.exit(run_script("noise_disturbance"))
