from ridegym.cli import main

raise SystemExit(main())
