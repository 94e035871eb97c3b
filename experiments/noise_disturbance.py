"""Study 'noise_disturbance' of `espijax reproduce`: `python experiments/noise_disturbance.py [--out DIR] [--quick]`."""

import sys

from espijax import run_study

if __name__ == "__main__":
    sys.exit(run_study("noise_disturbance"))
