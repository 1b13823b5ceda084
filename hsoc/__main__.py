from hsoc.cli import main

raise SystemExit(main())
