"""``python -m focalnav``: the same as the ``focalnav`` command."""

from focalnav.cli.main import main

raise SystemExit(main())
