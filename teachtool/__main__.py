"""``python -m teachtool``: same as the ``teachtool`` console script."""

from teachtool.cli import main

raise SystemExit(main())
