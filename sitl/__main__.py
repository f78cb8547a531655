"""`python -m sitl SCENARIO ...`: the SITL fleet without the mavplan CLI."""

from sitl.cli import main

raise SystemExit(main())
