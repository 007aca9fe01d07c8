"""One module per ``physaug`` subcommand (see :mod:`physaug.cli`)."""
