"""The ``manifam`` command installed with the package: the same program as the Rust binary."""

import signal
import sys

from ._native import cli_main


def main():
    # Ctrl-C stops the command at once, as it does the binary (runs resume from their store).
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    sys.stdout.flush()
    sys.exit(cli_main(["manifam", *sys.argv[1:]]))


if __name__ == "__main__":
    main()
