"""`python -m jaxcontinuum.cli`: the command line."""

from . import main

raise SystemExit(main())
