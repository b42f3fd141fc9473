"""Run the training-throughput benchmark (the same as `offer bench`); pass its options."""

import sys

from offer.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
