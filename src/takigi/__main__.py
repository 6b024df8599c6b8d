from takigi.cli import main

raise SystemExit(main())
