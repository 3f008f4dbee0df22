"""The ``trainbridge`` command: argument parsing and thin layers over the library functions."""
