"""The command line's one error: bad arguments, input or output paths."""

PROG = "jaxcontinuum"
MAX_ERRORS = 20  # problems listed per invalid input file


class UsageError(Exception):
    """Bad arguments, input or output path: reported on stderr, exit status 2."""
