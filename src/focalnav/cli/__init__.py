"""The ``focalnav`` command line (parses and prints; the work is done by library functions)."""
